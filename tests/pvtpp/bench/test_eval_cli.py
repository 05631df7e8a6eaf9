import json
import os
import pickle

import numpy as np
import pytest

from pvtpp.bench.evaluate import EvalError, evaluate_raw
from pvtpp.bench.latency import resolve_profile
from pvtpp.bench.rawio import write_raw_jsonl
from pvtpp.bench.runner import EmulatedTiming, OnlineRunner, RunConfig, run_dataset, tracker_factory_for
from pvtpp.bench.workflow import ScoringInputs, evaluate_dirs, write_gt_folder
from pvtpp.cli import main
from pvtpp.data.synthetic import make_synthetic
from pvtpp.records.official import write_official_pickle
from pvtpp.trackers.gt_noise import GtNoiseConfig

from .test_runner import ConstantVelocity


@pytest.fixture(scope="module")
def runs():
    ds = make_synthetic(n_sequences=3, n_frames=90, seed=2)
    out = {}
    for name, pred in (("plain", None), ("cv", lambda fps: ConstantVelocity(fps))):
        r = OnlineRunner(
            tracker_factory_for("gt-noise", GtNoiseConfig(seed=1)),
            EmulatedTiming(resolve_profile("xavier-siamrpn-mobile")),
            pred,
            RunConfig(seed=3),
            name=name,
        )
        out[name] = run_dataset(r, ds, progress=False)
    return ds, out


def test_round_trip_official_pickle_and_jsonl_give_the_same_numbers(tmp_path, runs):
    ds, out = runs
    gt = write_gt_folder(ds, tmp_path / "gt")
    for fmt in ("pkl", "jsonl"):
        for name, raws in out.items():
            for video, raw in raws.items():
                path = tmp_path / fmt / name / f"{video}.{fmt}"
                (write_official_pickle if fmt == "pkl" else write_raw_jsonl)(raw, path)
    a = evaluate_dirs(ScoringInputs(gt, tmp_path / "pkl"), tmp_path / "a.json")
    b = evaluate_dirs(ScoringInputs(gt, tmp_path / "jsonl"), tmp_path / "b.json")
    assert a["trackers"] == b["trackers"]
    mem = evaluate_raw(ds, "cv", out["cv"])
    assert mem.summary()["mAUC"] == a["trackers"]["cv"]["mAUC"]
    # the schema scripts rely on
    assert set(a) >= {"fps", "sigmas", "trackers"} and len(a["sigmas"]) == 51
    t = a["trackers"]["plain"]
    assert len(t["auc"]) == 51 and len(t["dp"]) == 51
    assert set(t["sequences"]) == set(ds.names())
    assert t["mAUC"] == pytest.approx(np.mean(t["auc"]))
    assert t["auc"][0] == pytest.approx(np.mean([v["auc"][0] for v in t["sequences"].values()]))
    # latency hurts less when more of it is permitted; the predictor helps on smooth motion
    assert t["auc"][-1] > t["auc"][0]
    assert a["trackers"]["cv"]["auc"][0] > t["auc"][0]
    # per-attribute results for the attributes the dataset ships
    attrs = {a for s in ds for a in s.attributes}
    assert set(t["attributes"]) == attrs


def _plain_run(tmp_path, ds, out):
    """The dataset's ground truth folder, and the "plain" tracker's raw results under raw/plain."""
    gt = write_gt_folder(ds, tmp_path / "gt")
    for video, raw in out["plain"].items():
        write_raw_jsonl(raw, tmp_path / "raw" / "plain" / f"{video}.jsonl")
    return gt


def test_cli_eval_writes_json_csv_plot(tmp_path, runs, capsys):
    ds, out = runs
    gt = _plain_run(tmp_path, ds, out)
    rc = main(
        [
            "bench", "eval", "--gt", str(gt), "--raw", str(tmp_path / "raw"), "--out", str(tmp_path / "r.json"),
            "--sigmas", "0:1:0.5",
        ]
    )  # fmt: skip
    assert rc == 0
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["sigmas"] == [0.0, 0.5, 1.0] and rep["fps"] == 30.0
    assert (tmp_path / "r.png").stat().st_size > 10_000
    assert (tmp_path / "r.csv").read_text().startswith("tracker,subset,n_sequences,mAUC,mDP")
    assert "plain" in capsys.readouterr().out


def test_cli_eval_old_output_flags_still_work_and_warn(tmp_path, runs, capsys):
    ds, out = runs
    gt = _plain_run(tmp_path, ds, out)
    rc = main(
        [
            "bench", "eval", "--gt", str(gt), "--raw", str(tmp_path / "raw"), "--out", str(tmp_path / "r.json"),
            "--sigmas", "0:1:0.5", "--plot", str(tmp_path / "fig.png"), "--csv", str(tmp_path / "t.csv"),
        ]
    )  # fmt: skip
    assert rc == 0
    assert (tmp_path / "fig.png").is_file() and (tmp_path / "t.csv").is_file()
    assert not (tmp_path / "r.png").exists()
    err = capsys.readouterr().err
    assert "--plot is deprecated, use --out" in err and "--csv is deprecated, use --out" in err


def _eval(tmp_path, gt):
    return main(
        ["bench", "eval", "--gt", str(gt), "--raw", str(tmp_path / "raw"), "--out", str(tmp_path / "o.json")]
    )


def test_cli_eval_bad_input_fails_with_a_clear_message(tmp_path, runs, capsys):
    ds, out = runs
    gt = write_gt_folder(ds, tmp_path / "gt")
    videos = list(out["plain"])
    d = tmp_path / "raw" / "plain"
    for video in videos[:-1]:
        write_official_pickle(out["plain"][video], d / f"{video}.pkl")
    assert _eval(tmp_path, gt) == 2
    assert f"no raw results for 1 video(s): {videos[-1]}" in capsys.readouterr().err

    class Evil:
        def __reduce__(self):
            return (os.system, ("echo pwned",))

    (d / f"{videos[-1]}.pkl").write_bytes(pickle.dumps({"results_raw": Evil()}))
    assert _eval(tmp_path, gt) == 2
    err = capsys.readouterr().err
    assert f"{videos[-1]}.pkl: refused to load" in err and "pwned" not in err

    obj = {
        "results_raw": [[1, 2, 3, 4], [1, 2, -3, 4]],
        "timestamps": [0.0, 0.1],
        "input_fidx": [0, 2],
        "runtime": [0, 0.05],
    }
    (d / f"{videos[-1]}.pkl").write_bytes(pickle.dumps(obj))
    assert _eval(tmp_path, gt) == 2
    err = capsys.readouterr().err
    assert f"video '{videos[-1]}': row 1: box [1.0, 2.0, -3.0, 4.0] has a negative size" in err

    obj["results_raw"][1][2] = 3
    obj["timestamps"] = [0.2, 0.1]
    (d / f"{videos[-1]}.pkl").write_bytes(pickle.dumps(obj))
    assert _eval(tmp_path, gt) == 2
    assert "row 1: timestamp 0.1 s goes backwards" in capsys.readouterr().err


def test_fps_mismatch_is_an_error(runs):
    ds, out = runs
    with pytest.raises(EvalError, match="recorded at 30.0 fps, evaluating at 25"):
        evaluate_raw(ds, "plain", out["plain"], fps=25.0)


def test_cli_run_and_demo(tmp_path):
    rc = main(
        [
            "bench", "run", "--dataset", "synthetic", "--synthetic-sequences", "2", "--synthetic-frames", "40",
            "--latency", "xavier-siammask", "--set", "center_noise=0.1", "--raw-format", "pkl", "--out", str(tmp_path / "raw"),
        ]
    )  # fmt: skip
    assert rc == 0
    files = sorted(p.name for p in (tmp_path / "raw" / "gt-noise+none@xavier-siammask-v1").iterdir())
    assert files == ["gt", "synth000.pkl", "synth001.pkl"]
    assert main(["bench", "run", "--dataset", "synthetic", "--set", "bogus=1", "--out", str(tmp_path)]) == 2
    rc = main(["bench", "demo", "--out", str(tmp_path / "demo"), "--sequences", "2", "--frames", "60"])
    assert rc == 0
    rep = json.loads((tmp_path / "demo" / "elae.json").read_text())
    names = list(rep["trackers"])
    assert any("xavier-siamrpn-r50" in n for n in names) and any("fixed-10ms" in n for n in names)
    slow = next(v for n, v in rep["trackers"].items() if "r50" in n and "+none@" in n)
    fast = next(v for n, v in rep["trackers"].items() if "fixed-10ms" in n and "+none@" in n)
    assert fast["mAUC"] > slow["mAUC"]
    # every registered demo predictor runs too, and the Kalman filter helps the slow tracker
    assert any("+kf@" in n for n in names) and any("+pvtpp-m@" in n for n in names)
    slow_kf = next(v for n, v in rep["trackers"].items() if "r50" in n and "+kf@" in n)
    assert slow_kf["mAUC"] > slow["mAUC"]
    assert (tmp_path / "demo" / "elae.png").is_file()


def test_official_uavdt_pickle_names_map_to_videos(runs):
    ds, out = runs
    renamed = {f"{v}_gt": r for v, r in out["plain"].items()}
    a = evaluate_raw(ds, "plain", renamed)
    b = evaluate_raw(ds, "plain", out["plain"])
    assert a.summary() == b.summary()


def test_cli_pair_writes_the_official_per_sigma_layout(tmp_path, runs):
    ds, out = runs
    gt = _plain_run(tmp_path, ds, out)
    rc = main(
        [
            "bench",
            "pair",
            "--gt",
            str(gt),
            "--raw",
            str(tmp_path / "raw"),
            "--out",
            str(tmp_path / "p"),
            "--sigmas",
            "0,0.5,1",
        ]
    )
    assert rc == 0
    assert sorted(p.name for p in (tmp_path / "p" / "plain").iterdir()) == ["0.0", "0.5", "1.0"]
    video = ds.names()[0]
    rows = np.loadtxt(tmp_path / "p" / "plain" / "0.5" / f"{video}.txt", delimiter=",")
    from pvtpp.bench.pairing import pair

    assert np.array_equal(rows, pair(out["plain"][video], ds[video].n_frames, np.array([0.5]), 30.0)[0])


def test_emulated_runs_write_identical_files(tmp_path):
    from pvtpp.bench.workflow import run_to_dir

    kw = dict(dataset="synthetic", tracker="gt-noise", predictor="none", latency="xavier-siammask")
    a = run_to_dir(out_root=tmp_path / "a", synthetic_sequences=2, synthetic_frames=50, seed=4, **kw)
    b = run_to_dir(out_root=tmp_path / "b", synthetic_sequences=2, synthetic_frames=50, seed=4, **kw)
    c = run_to_dir(out_root=tmp_path / "c", synthetic_sequences=2, synthetic_frames=50, seed=5, **kw)
    for name in ("synth000.jsonl", "synth001.jsonl"):
        assert (a / name).read_bytes() == (b / name).read_bytes()
        assert (a / name).read_bytes() != (c / name).read_bytes()


def test_a_flight_log_with_its_mission_summary_beside_it_is_scored_on_the_follow_phase(tmp_path, runs):
    """Issue 17: frames after the follow phase (the landing) do not count when the summary is known."""
    import dataclasses

    ds, out = runs
    gt = write_gt_folder(ds, tmp_path / "gt")
    for name, bad_tail in (("clean", False), ("landing", True)):
        for video, raw in out["plain"].items():
            if bad_tail:  # outputs far off the target from frame 80 on, beyond the window's σ reach
                boxes = raw.boxes_xywh.copy()
                boxes[raw.frame_index >= 80] = [1.0, 1.0, 2.0, 2.0]
                raw = dataclasses.replace(raw, boxes_xywh=boxes)
            path = tmp_path / name / "none" / f"{video}.jsonl"
            write_raw_jsonl(raw, path)
            (tmp_path / f"{name}_all" / "none").mkdir(parents=True, exist_ok=True)
            write_raw_jsonl(raw, tmp_path / f"{name}_all" / "none" / f"{video}.jsonl")
            summary = {"frames": {"eval_first": 0, "eval_last": 44}, "acquisition": None}
            path.with_name(f"{video}.summary.json").write_text(json.dumps(summary))
    clean = evaluate_dirs(ScoringInputs(gt, tmp_path / "clean"), tmp_path / "c.json")["trackers"]["none"]
    landing = evaluate_dirs(ScoringInputs(gt, tmp_path / "landing"), tmp_path / "l.json")["trackers"]["none"]
    whole = evaluate_dirs(ScoringInputs(gt, tmp_path / "landing_all"), tmp_path / "w.json")["trackers"][
        "none"
    ]
    clean_whole = evaluate_dirs(ScoringInputs(gt, tmp_path / "clean_all"), tmp_path / "cw.json")["trackers"][
        "none"
    ]
    assert landing["mAUC"] == clean["mAUC"]  # the tail after the follow phase is not scored
    assert whole["mAUC"] < clean_whole["mAUC"] - 0.02  # without the summary it is
    assert clean["mAUC"] != clean_whole["mAUC"]
