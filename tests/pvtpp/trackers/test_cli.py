import json

from pvtpp.cli import main


def test_tracker_eval_writes_auc_and_dp(tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = main(
        [
            "tracker",
            "eval",
            "opencv-mil",
            "--sequences",
            "1",
            "--frames",
            "8",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert rc == 0
    res = json.loads(out.read_text())
    assert res[0]["tracker"] == "opencv-mil" and res[0]["n_frames"] == 7
    assert 0.0 <= res[0]["auc"] <= 1.0 and 0.0 <= res[0]["dp"] <= 1.0
    assert len(res[0]["success"]) == 21 and res[0]["success"][0] >= res[0]["success"][-1]
    assert (tmp_path / "r.png").stat().st_size > 1000
    assert "opencv-mil" in capsys.readouterr().out


def test_tracker_eval_checks_the_ids_before_generating_sequences(monkeypatch, capsys):
    import pvtpp.trackers.evaluate as ev

    def no_work(*a, **k):
        raise AssertionError("sequences generated before the tracker ids were checked")

    monkeypatch.setattr(ev, "generate_sequence", no_work)
    assert main(["tracker", "eval", "ds", "--no-progress"]) == 2
    assert "ds" in capsys.readouterr().err
    assert main(["tracker", "eval", "opencv-mil,ds", "--no-progress"]) == 2


def _write_dtb70(root, n_frames=8, missing_frame=5):
    """A one-sequence DTB70-layout dataset (the layout of `flight-sim dataset`), one frame not annotated."""
    import cv2
    import numpy as np

    from pvtpp.data.aerial import AerialConfig, generate_sequence

    seq = generate_sequence(3, AerialConfig(n_frames=n_frames))
    d = root / "sim_000"
    (d / "img").mkdir(parents=True)
    rows = []
    for i, (frame, box) in enumerate(zip(seq.frames, seq.boxes)):
        cv2.imwrite(str(d / "img" / f"{i + 1:05d}.jpg"), frame)
        xywh = [box.x_px, box.y_px, box.w_px, box.h_px] if i != missing_frame else [np.nan] * 4
        rows.append(",".join(str(v) for v in xywh))
    (d / "groundtruth_rect.txt").write_text("\n".join(rows) + "\n")
    return seq


def test_tracker_eval_scores_a_dataset_on_disk(tmp_path, capsys):
    _write_dtb70(tmp_path / "ds")
    out = tmp_path / "r.json"
    rc = main(
        [
            "tracker",
            "eval",
            "opencv-mil",
            "--dataset",
            str(tmp_path / "ds"),
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert rc == 0
    res = json.loads(out.read_text())
    # 8 frames: the init frame and the one without ground truth are not scored
    assert res[0]["n_frames"] == 6 and list(res[0]["per_sequence_auc"]) == ["sim_000"]
    assert 0.0 <= res[0]["auc"] <= 1.0
    assert "sim_000" not in capsys.readouterr().err


def test_tracker_eval_on_the_plain_folder_layout_says_it_holds_no_images(tmp_path, capsys):
    (tmp_path / "gt").mkdir()
    (tmp_path / "gt" / "v1.txt").write_text("1,2,10,10\n2,3,10,10\n")
    assert main(["tracker", "eval", "opencv-mil", "--dataset", str(tmp_path / "gt"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "holds annotations only" in err and "gt-noise" in err and "dtb70" in err


def test_tracker_train_rejects_unknown_config_keys(tmp_path, capsys):
    assert main(["tracker", "train", "--set", "stepz=3", "--out", str(tmp_path / "x.pt")]) == 2
    err = capsys.readouterr().err
    assert "stepz" in err and "unknown key" in err
    assert not (tmp_path / "x.pt").exists()


def test_profile_writes_a_loadable_latency_profile(tmp_path, capsys):
    from pvtpp.bench.latency import load_profile

    out = tmp_path / "here.yaml"
    rc = main(
        [
            "profile",
            "opencv-mil",
            "--frames",
            "5",
            "--width",
            "320",
            "--height",
            "240",
            "--out",
            str(out),
            "--platform",
            "ci-box",
        ]
    )
    assert rc == 0
    prof = load_profile(out)
    assert prof.platform == "ci-box" and prof.model == "opencv-mil" and prof.id == "ci-box-opencv-mil"
    assert prof.track.kind == "trace" and len(prof.track.trace_ms) == 4
    assert all(v > 0 for v in prof.track.trace_ms) and prof.init.ms > 0
    s = prof.sampler(0)
    assert s.track_s() == prof.track.trace_ms[0] / 1000.0


def test_tracker_train_print_config_shows_the_resolved_config(tmp_path, capsys):
    import yaml

    from pvtpp.config import from_dict
    from pvtpp.trackers.training import TrackerTrainConfig

    assert (
        main(["tracker", "train", "--print-config", "--set", "steps=7", "--out", str(tmp_path / "x.pt")]) == 0
    )
    cfg = from_dict(TrackerTrainConfig, yaml.safe_load(capsys.readouterr().out))
    assert cfg.steps == 7 and not (tmp_path / "x.pt").exists()
