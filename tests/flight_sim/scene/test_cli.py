import json
import subprocess
import sys

from flight_sim.cli import main
from flight_sim.scene.scenarios import SCENARIOS


def test_list_prints_each_id_then_description(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split("\t")[0] for line in lines] == SCENARIOS.ids()
    for line, entry in zip(lines, SCENARIOS.entries()):
        assert line == f"{entry.id}\t{entry.description}"


def test_render_writes_a_video(tmp_path, capsys):
    import cv2

    out = tmp_path / "clip.avi"
    assert main(["render", "--scenario", "follow-car-v0", "--out", str(out), "--duration", "0.4"]) == 0
    cap = cv2.VideoCapture(str(out))
    frames = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        frames.append(img)
    cap.release()
    assert len(frames) == 12 and frames[0].shape == (480, 640, 3)
    assert "wrote 12 frames (in_view 12" in capsys.readouterr().out
    # the drawn box is green: more pure-green pixels than the scene itself has
    g = frames[0].astype(int)
    assert ((g[..., 1] > 180) & (g[..., 2] < 100) & (g[..., 0] < 100)).sum() > 60


def test_unknown_scenario_lists_known_ones(tmp_path, capsys):
    assert main(["render", "--scenario", "follow-cat-v0", "--out", str(tmp_path / "x.mp4")]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'follow-cat-v0'" in err and "follow-car-v0" in err
    assert main(["dataset", "--scenario", "nope", "--sequences", "1", "--out", str(tmp_path)]) == 2
    assert "Known: " in capsys.readouterr().err


def test_dataset_cli(tmp_path, capsys):
    rc = main(
        [
            "dataset",
            "--scenario",
            "follow-person-v0",
            "--sequences",
            "1",
            "--frames",
            "4",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0
    assert (tmp_path / "follow-person-v0_000" / "img" / "00004.jpg").exists()
    assert json.loads((tmp_path / "dataset.json").read_text())["sequences"][0]["frames"] == 4
    assert "wrote 1 sequences" in capsys.readouterr().out
    assert (
        main(["dataset", "--scenario", "follow-person-v0", "--sequences", "0", "--out", str(tmp_path)]) == 2
    )


def test_cli_start_up_stays_light():
    code = (
        "import sys, flight_sim.cli; flight_sim.cli.build_parser();"
        "import flight_sim.scene.scenarios;"
        "heavy = [m for m in ('torch', 'cv2', 'jsbsim', 'zenoh', 'pymavlink') if m in sys.modules];"
        "assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_set_overrides_a_scenario_field(tmp_path, capsys):
    rc = main(
        ["dataset", "--scenario", "follow-car-v0", "--sequences", "1", "--frames", "3", "--out", str(tmp_path),
         "--set", "camera.width_px=320", "--set", "camera.height_px=240"]
    )  # fmt: skip
    assert rc == 0
    meta = json.loads((tmp_path / "dataset.json").read_text())
    assert meta["intrinsics"]["width_px"] == 320
    import cv2

    assert cv2.imread(str(tmp_path / "follow-car-v0_000" / "img" / "00001.jpg")).shape == (240, 320, 3)
    capsys.readouterr()
    assert (
        main(
            [
                "render",
                "--scenario",
                "follow-car-v0",
                "--out",
                str(tmp_path / "x.avi"),
                "--set",
                "camera.fov=3",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "camera.fov" in err and "unknown key" in err
