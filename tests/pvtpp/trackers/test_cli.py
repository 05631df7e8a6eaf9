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
            "--json",
            str(out),
            "--plot",
            str(tmp_path / "p.png"),
            "--no-progress",
        ]
    )
    assert rc == 0
    res = json.loads(out.read_text())
    assert res[0]["tracker"] == "opencv-mil" and res[0]["n_frames"] == 7
    assert 0.0 <= res[0]["auc"] <= 1.0 and 0.0 <= res[0]["dp"] <= 1.0
    assert len(res[0]["success"]) == 21 and res[0]["success"][0] >= res[0]["success"][-1]
    assert (tmp_path / "p.png").stat().st_size > 1000
    assert "opencv-mil" in capsys.readouterr().out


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
