"""Flight log: schema, crash safety (kill -9), CLE offline, and the cle CLI."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.cli import main as cli_main
from companion.flight_records import logged_commands
from pvtpp.bench.cle import read_annotations, rescore, summarize_cle
from pvtpp.data.base import DatasetError
from pvtpp.records.flightlog import FlightLogWriter, FlightRecord, read_flight_log
from pvtpp.records.raw import RawFormatError

ROOT = Path(__file__).resolve().parents[2]


def rec(i: int, box, pred=None) -> FlightRecord:
    t = i / 30
    return FlightRecord(i, t, t, t + 0.04, box, 0.9, "ACTIVE", pred_frame=i + 1, pred_box_xywh=pred)


def test_roundtrip_and_truncated_tail(tmp_path):
    p = tmp_path / "f.jsonl"
    with FlightLogWriter(p, {"fps": 30}) as w:
        w.write(rec(0, [10, 10, 20, 20]))
        w.write(rec(1, None))
    with open(p, "a") as f:
        f.write('{"kind":"frame","frame_index":2,"t_capt')  # the writer died here
    log = read_flight_log(p)
    assert log.truncated_tail and [r.frame_index for r in log.records] == [0, 1]
    assert log.records[0].box.cx_px == 20 and log.records[1].box is None
    assert log.header["meta"]["fps"] == 30 and log.header["schema"] == "pvtpp.raw"
    assert log.header["meta"]["format"] == "pvtpp-flightlog/1"


def test_corrupt_middle_line_is_an_error_naming_the_line(tmp_path):
    p = tmp_path / "f.jsonl"
    with FlightLogWriter(p) as w:
        w.write(rec(0, [1, 1, 2, 2]))
    with open(p, "a") as f:
        f.write("not json\n")
        f.write(rec(1, [1, 1, 2, 2]).to_json() + "\n")
    with pytest.raises(RawFormatError, match=r"f.jsonl:3: not valid JSON"):
        read_flight_log(p)


def test_nan_is_never_written(tmp_path):
    p = tmp_path / "f.jsonl"
    with FlightLogWriter(p) as w, pytest.raises(ValueError):
        w.write(FlightRecord(0, 0.0, 0.0, 0.1, [float("nan"), 1, 2, 3], 0.5, "ACTIVE"))


def test_annotations_and_cle(tmp_path):
    gt = tmp_path / "gt.txt"
    gt.write_text("0,0,10,10\n3,4,10,10\nNaN,NaN,NaN,NaN\n")
    ann = read_annotations(gt)
    assert ann[2] is None
    records = rescore([rec(0, [0, 0, 10, 10], [3, 4, 10, 10]), rec(1, [0, 0, 10, 10], [0, 0, 10, 10])], ann)
    assert records[0].cle_px == 0.0 and records[0].cle_pred_px == pytest.approx(0.0)
    assert records[1].cle_px == pytest.approx(5.0) and records[1].cle_pred_px is None  # frame 2 absent
    s = summarize_cle(records)
    assert s.n_scored == 2 and s.mean_cle_px == pytest.approx(2.5) and s.dp20 == 1.0
    bad = tmp_path / "bad.txt"
    bad.write_text("1,2,3\n")
    with pytest.raises(DatasetError, match="bad.txt: row 1: expected 4 values"):
        read_annotations(bad)


def _log_and_gt(tmp_path, n_frames: int, n_gt: int):
    """A flight log of ``n_frames`` results 5 px off a ground truth of ``n_gt`` rows (x + 3, y 4)."""
    log = tmp_path / "f.jsonl"
    with FlightLogWriter(log, {"fps": 30}) as w:
        for i in range(n_frames):
            w.write(rec(i, [i, 0, 10, 10], [i + 1, 0, 10, 10]))
    gt = tmp_path / "gt.txt"
    gt.write_text("".join(f"{i + 3},4,10,10\n" for i in range(n_gt)))
    return log, gt


def test_cle_cli_summary_and_plot(tmp_path, capsys):
    log, gt = _log_and_gt(tmp_path, 20, 25)
    out_json = tmp_path / "s.json"
    rc = cli_main(
        [
            "cle",
            "--log",
            str(log),
            "--gt",
            str(gt),
            "--out",
            str(out_json),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "mean CLE (raw)     5.00 px" in text
    assert (tmp_path / "s.png").stat().st_size > 5000  # the plot beside --out
    s = json.loads(out_json.read_text())
    assert s["mean_cle_px"] == pytest.approx(5.0) and s["mean_cle_pred_px"] == pytest.approx(5.0)


def test_cle_cli_old_output_flags_still_work_and_warn(tmp_path, capsys):
    log, gt = _log_and_gt(tmp_path, 5, 5)
    argv = ["cle", "--log", str(log), "--gt", str(gt), "--plot", str(tmp_path / "c.png")]
    argv += ["--json", str(tmp_path / "j.json")]
    assert cli_main(argv) == 0
    assert (tmp_path / "c.png").is_file() and json.loads((tmp_path / "j.json").read_text())["n_scored"] == 5
    err = capsys.readouterr().err
    assert "--plot is deprecated, use --out" in err and "--json is deprecated, use --out" in err


def test_kill_minus_9_mid_flight_leaves_a_readable_log(tmp_path):
    log = tmp_path / "flight.jsonl"
    env = {**os.environ, "MAVLINK20": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests.companion.flight_child", str(log), "14741", "14742"], env=env, cwd=ROOT
    )
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if log.exists() and log.read_text().count('"type":"result"') > 40:  # commands have lines too
                break
            assert proc.poll() is None, "the companion child exited early"
            time.sleep(0.05)
        else:
            pytest.fail("the companion child wrote no records")
        time.sleep(0.3)
        size_before_kill = log.stat().st_size
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    flight = read_flight_log(log)
    assert len(flight.records) > 40
    idx = [r.frame_index for r in flight.records]
    assert idx == sorted(idx) and len(set(idx)) == len(idx)
    assert log.stat().st_size >= size_before_kill  # everything flushed before the kill is there
    assert logged_commands(flight)  # command records, written as sent
    assert all(r.status in ("ACTIVE", "COASTING") for r in flight.records)


def test_a_flight_log_is_a_bench_raw_result_and_a_missions_log(tmp_path):
    from companion.app import forecast_count
    from missions.records import read_flight
    from pvtpp.bench.rawio import read_raw_jsonl
    from tests.companion.harness import make_rig

    log = tmp_path / "flight.jsonl"
    with make_rig(14743, 14744, log_path=log) as rig:
        rig.step(n=3)
        rig.companion.request_track(rig.camera_src.true_box(rig.clock.now_s()), rig.clock.now_s())
        rig.step(n=150)
    ours = read_flight_log(log)
    raw = read_raw_jsonl(log)
    theirs, _ = read_flight(log)
    n = len(ours.records)
    assert n > 25 and raw.n_results == n and len(theirs) == n
    assert raw.frame_index.tolist() == [r.frame_index for r in ours.records]
    assert raw.t_done_s.tolist() == [r.t_done_s for r in ours.records]
    assert raw.has_forecasts and raw.forecast_t_made_s.min() >= raw.t_done_s.min()
    # forecasts are for the frame shown when the result became available and the ones after it
    # (e-LAE: frame i's estimate is whatever is known before frame i + 1 is exposed)
    for rec in ours.records:
        if rec.predictions:
            first = math.floor(rec.predictions[0].t_made_s * 30.0 + 1e-6)
            n = forecast_count(rec.t_done_s - rec.t_start_s, 30.0)
            assert [p.target_frame for p in rec.predictions] == [first + k for k in range(n)]
    assert all(m < (t + 1) / 30.0 for t, m in zip(raw.forecast_target, raw.forecast_t_made_s))
    r = ours.records[-1]
    cmds = logged_commands(ours)
    assert cmds and {c.kind for c in cmds} >= {"velocity_body", "gimbal_rate"}
    assert not any(rec.commands for rec in ours.records)  # commands are records of their own now
    assert r.vehicle["down_m"] == -20.0 and r.status == "ACTIVE"
    # the replay source can re-run the flight's schedule
    assert [rec.t_capture_s for rec in ours.records] == sorted(rec.t_capture_s for rec in ours.records)


def test_pvtpp_bench_eval_scores_a_flight(tmp_path, capsys):
    """The flight log is a raw-results file: ``pvtpp bench eval`` scores it against annotations."""
    from pvtpp.cli import main as pvtpp_main
    from tests.companion.doubles import SyntheticCamera
    from tests.companion.harness import make_rig

    raw = tmp_path / "raw" / "test-blob"
    raw.mkdir(parents=True)
    log = raw / "flight.jsonl"
    with make_rig(14745, 14746, log_path=log) as rig:
        rig.step(n=3)
        rig.companion.request_track(rig.camera_src.true_box(0.0), rig.clock.now_s())
        rig.step(n=200)
        n_frames = rig.companion.newest.frame_index + 1
    gt = tmp_path / "gt"
    gt.mkdir()
    cam = SyntheticCamera(None)
    (gt / "flight.txt").write_text(
        "".join("{},{},{},{}\n".format(*cam.true_box(i / 30).to_xywh()) for i in range(n_frames))
    )
    out = tmp_path / "report.json"
    rc = pvtpp_main(
        [
            "bench",
            "eval",
            "--gt",
            str(gt),
            "--raw",
            str(tmp_path / "raw"),
            "--out",
            str(out),
            "--format",
            "folder",
        ]
    )
    assert rc == 0, capsys.readouterr()
    report = json.loads(out.read_text())
    scores = report["trackers"]["test-blob"]
    assert min(scores["auc"]) > 0.7 and min(scores["dp"]) > 0.9  # the blob tracker is accurate


def test_forecasts_between_results_are_rawio_prediction_lines(tmp_path):
    from missions.records import read_flight
    from pvtpp.bench.rawio import read_raw_jsonl

    path = tmp_path / "f.jsonl"
    with FlightLogWriter(path) as w:
        w.write(rec(0, [10.0, 20.0, 30.0, 40.0]))
        w.write_prediction(2, [12.0, 21.0, 30.0, 40.0], 2 / 30 + 0.001, 0)
        with pytest.raises(ValueError, match="frame 3.*not finite"):
            w.write_prediction(3, [math.nan, 21.0, 30.0, 40.0], 0.1, 0)
        w.write(rec(3, [16.0, 22.0, 30.0, 40.0]))
        assert w.n_records == 2 and w.n_predictions == 1
    raw = read_raw_jsonl(path)  # the benchmark scores it as a forecast
    k = raw.forecast_target.tolist().index(2)
    assert raw.forecast_t_made_s[k] == pytest.approx(2 / 30 + 0.001) and raw.forecast_boxes_xywh[k][0] == 12.0
    assert [r.frame_index for r in read_flight_log(path).records] == [0, 3]  # frame records only
    _, (p,) = read_flight(path)
    assert p.target_frame == 2 and p.box.x_px == 12.0 and p.t_made_s == pytest.approx(2 / 30 + 0.001)
