import csv
import json

import numpy as np
import pytest

from flight_sim.scene.chase import ChaseCamera, ChaseSpec
from flight_sim.scene.dataset import ATTRIBUTES, export_dataset, sequence_attributes
from flight_sim.scene.scenarios import get_scenario
from flight_sim.scene.world import World
from pvtpp.data.base import read_annotation


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds")
    sc = get_scenario("follow-car-distractors-v0")
    infos = export_dataset(sc, 2, out, seed=5, n_frames=12, show_progress=False)
    return sc, out, infos


def test_layout_and_ground_truth(exported):
    sc, out, infos = exported
    assert [i.name for i in infos] == ["follow-car-distractors-v0_000", "follow-car-distractors-v0_001"]
    for info in infos:
        seq = out / info.name
        assert sorted(p.name for p in (seq / "img").iterdir()) == [f"{k:05d}.jpg" for k in range(1, 13)]
        gt = read_annotation(seq / "groundtruth_rect.txt")
        assert gt.shape == (12, 4)
        flags = (seq / "attributes.txt").read_text().strip().split(",")
        assert len(flags) == len(ATTRIBUTES) and set(flags) <= {"0", "1"}
        assert flags[ATTRIBUTES.index("SOB")] == "1"  # look-alike distractors
        with open(seq / "frames.csv") as f:
            rows = list(csv.DictReader(f))
        assert len(rows) == 12 and rows[0]["frame"] == "1"
        for row, box in zip(rows, gt):
            assert (row["visibility"] == "2") == bool(np.isnan(box[0]))
    # the boxes are the world's ground truth for the recorded chase camera (rounded to 0.01 px)
    meta = json.loads((out / "dataset.json").read_text())
    s1 = meta["sequences"][1]
    world = World(sc, s1["world_seed"])
    chase = ChaseCamera(world, ChaseSpec(**s1["chase"]))
    gt1 = read_annotation(out / infos[1].name / "groundtruth_rect.txt")
    for k in (0, 7):
        t = s1["start_s"] + k / sc.camera.fps
        g = world.ground_truth(chase.pose(t), t, k)
        np.testing.assert_allclose(gt1[k], [g.x_px, g.y_px, g.w_px, g.h_px], atol=0.006)
    with open(out / "attributes.csv") as f:
        table = list(csv.reader(f))
    assert table[0] == ["sequence", "frames", *ATTRIBUTES]
    assert [r[0] for r in table[1:]] == [i.name for i in infos]
    assert meta["intrinsics"]["width_px"] == 640 and meta["fps"] == 30.0


def test_sequences_differ_and_export_is_reproducible(exported, tmp_path):
    sc, out, infos = exported
    a = (out / infos[0].name / "img" / "00003.jpg").read_bytes()
    b = (out / infos[1].name / "img" / "00003.jpg").read_bytes()
    assert a != b
    assert infos[0].chase != infos[1].chase
    again = export_dataset(sc, 1, tmp_path, seed=5, n_frames=12, show_progress=False)
    assert again[0] == infos[0]
    assert (tmp_path / infos[0].name / "img" / "00003.jpg").read_bytes() == a
    assert (tmp_path / infos[0].name / "groundtruth_rect.txt").read_text() == (
        out / infos[0].name / "groundtruth_rect.txt"
    ).read_text()


def test_attribute_flags():
    n = 5
    ext = np.tile([100.0, 100.0, 20.0, 40.0], (n, 1))
    box = ext.copy()
    inside = np.ones(n)
    vis = np.ones(n)
    gains = np.ones(n)
    flags = sequence_attributes(ext, box, inside, vis, gains, sob=False)
    assert flags == {**dict.fromkeys(ATTRIBUTES, 0), "CM": 1}
    big = ext.copy()
    big[3, 2:] *= 2.5  # scale x2.5, same aspect ratio
    assert sequence_attributes(big, big, inside, vis, gains, False)["SV"] == 1
    assert sequence_attributes(big, big, inside, vis, gains, False)["ARC"] == 0
    moved = box.copy()
    moved[2, 0] += 30
    assert sequence_attributes(ext, moved, inside, vis, gains, False)["FM"] == 1
    occl_vis = vis.copy()
    occl_vis[1] = 0.5
    f = sequence_attributes(ext, box, inside, occl_vis, gains, False)
    assert (f["POC"], f["FOC"], f["OV"]) == (1, 0, 0)
    hidden = box.copy()
    hidden[2] = np.nan
    occl_vis[2] = 0.0
    f = sequence_attributes(ext, hidden, inside, occl_vis, gains, False)
    assert f["FOC"] == 1 and f["OV"] == 0
    clipped = inside.copy()
    clipped[4] = 0.4
    assert sequence_attributes(ext, box, clipped, np.minimum(vis, clipped), gains, False)["OV"] == 1
    assert sequence_attributes(ext, box, inside, vis, np.array([1.0, 1.1, 1.2, 1.0, 0.9]), True)["IV"] == 1
    tiny = box.copy()
    tiny[:, 2:] = 10.0
    assert sequence_attributes(ext, tiny, inside, vis, gains, False)["LR"] == 1


def test_bad_inputs(tmp_path):
    bad = tmp_path / "groundtruth_rect.txt"
    bad.write_text("1,2,3,4\n1,2,3\n")
    with pytest.raises(ValueError, match=r"groundtruth_rect.txt: row 2: expected 4 values"):
        read_annotation(bad)
    bad.write_text("1,2,x,4\n")
    with pytest.raises(ValueError, match=r"groundtruth_rect.txt: row 1: not a number"):
        read_annotation(bad)
    bad.write_text("NaN,NaN,NaN,NaN\n1\t2\t3\t4\n")
    g = read_annotation(bad)
    assert np.isnan(g[0]).all() and list(g[1]) == [1, 2, 3, 4]
    sc = get_scenario("follow-car-v0")
    with pytest.raises(ValueError, match="n_sequences"):
        export_dataset(sc, 0, tmp_path, show_progress=False)
    with pytest.raises(ValueError, match="at least 2 frames"):
        export_dataset(sc, 1, tmp_path, n_frames=1, show_progress=False)


def test_export_loads_with_the_benchmark_dtb70_loader(exported):
    from pvtpp.data.dtb import load_dtb70
    from pvtpp.data.formats import detect_format

    _, out, infos = exported
    assert detect_format(out) == "dtb70"
    ds = load_dtb70(out)
    assert [s.name for s in ds.sequences] == [i.name for i in infos]
    seq = ds.sequences[0]
    np.testing.assert_array_equal(seq.gt_xywh, read_annotation(out / infos[0].name / "groundtruth_rect.txt"))
    img = seq.frames.read(0)
    assert img.shape == (480, 640, 3)


def test_cli_and_module_name_the_same_layouts():
    from flight_sim.scene import cli_dataset, dataset

    assert cli_dataset.LAYOUTS == dataset.LAYOUTS


@pytest.mark.parametrize(
    ("layout", "gt", "image"),
    [
        ("dtb70", "{seq}/groundtruth_rect.txt", "{seq}/img/00001.jpg"),
        ("uav123", "anno/{seq}.txt", "data_seq/{seq}/000001.jpg"),
    ],
)
def test_flight_sim_dataset_layout_loads_with_pvtpp(tmp_path, capsys, layout, gt, image):
    from flight_sim.cli import main as flight_sim
    from pvtpp.cli import main as pvtpp
    from pvtpp.data.formats import detect_format, open_dataset

    out = tmp_path / layout
    argv = ["dataset", "--scenario", "follow-car-distractors-v0", "--sequences", "1", "--frames", "6"]
    assert flight_sim([*argv, "--seed", "5", "--layout", layout, "--out", str(out)]) == 0
    seq = "follow-car-distractors-v0_000"
    assert (out / gt.format(seq=seq)).is_file() and (out / image.format(seq=seq)).is_file()
    assert json.loads((out / "dataset.json").read_text())["format"] == layout
    assert detect_format(out) == layout
    ds = open_dataset(out, layout)
    assert ds.names() == [seq] and ds[seq].n_frames == 6 and ds[seq].frame(0).shape == (480, 640, 3)
    assert ds.name == f"flight-sim follow-car-distractors-v0 ({layout.upper()} layout)"
    if layout == "uav123":  # the 12 UAV123 flags, SOB (distractors) and CM set, BC / VC not computed
        assert {"SOB", "CM"} <= ds[seq].attributes and not {"BC", "VC"} & ds[seq].attributes
    report = tmp_path / f"{layout}.json"
    rc = pvtpp(
        ["tracker", "eval", "opencv-mil", "--dataset", str(out), "--format", layout, "--out", str(report)]
    )
    assert rc == 0
    res = json.loads(report.read_text())
    assert list(res[0]["per_sequence_auc"]) == [seq]
    capsys.readouterr()


def test_an_unknown_layout_is_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown layout 'got10k'"):
        export_dataset(get_scenario("follow-car-v0"), 1, tmp_path, n_frames=2, layout="got10k")
    with pytest.raises(SystemExit):
        from flight_sim.cli import main

        main(
            ["dataset", "--scenario", "follow-car-v0", "--sequences", "1", "--layout", "got10k", "--out", "x"]
        )
