"""`mission compare --jobs N` (runs in worker processes, distinct port blocks, same results) and the
latency recovery against the zero-latency reference run (with the wrong-object time)."""

import csv
import json

import pytest

from missions.compare import FlyRun, RunRequest, compare, zero_latency_spec
from missions.launch import RunnerOptions, RunnerPorts
from missions.records import TruthWriter
from missions.recovery import read_recovery, recovery, recovery_rows
from missions.report import pair_frames, wrong_object_time
from missions.spec import LatencyChoice, MissionSpec, PredictorSpec, TrackerSpec
from tests.missions.test_report import _log_lines, _truth, _write_log, records_of

# the toy model: mean CLE 2 px at zero latency, each predictor wins back this much of the cost
_GAIN = {"none": 0.0, "kf": 0.5, "pvtpp-m": 0.8}


def _spec():
    return MissionSpec(
        name="m",
        duration_s=5.0,
        scenario="follow-car-v0",
        tracker=TrackerSpec("t"),
        seed=3,
        latency=LatencyChoice(fixed_ms=45.0),
        predictor=PredictorSpec("none"),
    )


def toy_run(req: RunRequest):
    """Module level: pickled into the worker processes of --jobs."""
    import os

    lat = req.spec.latency_spec.fixed_ms
    cle = 2.0 + 0.4 * lat * (1.0 - _GAIN[req.spec.predictor.name])
    return {
        "cle_mean_px": cle,
        "dp20": 0.9,
        "auc": 0.5,
        "target_in_view_ratio": 1.0,
        "lost_events": 0,
        "failure": None,
        "pid": os.getpid(),
        "index": req.index,
    }


def test_run_ports_never_collide():
    for base in (RunnerPorts(), RunnerPorts.block(26500, 26503)):
        runs = [base.for_run(i) for i in range(6)]
        assert runs[0] == base
        mav = [p for r in runs for p in (r.vehicle_port, r.gcs_port, r.camera_port)]
        zen = [r.zenoh_endpoint for r in runs]
        assert len(set(mav)) == len(mav) and len(set(zen)) == len(zen)
        assert all(z.startswith("tcp/127.0.0.1:") for z in zen)


def test_fly_run_moves_each_run_to_its_port_block():
    fly = FlyRun(RunnerOptions(ports=RunnerPorts.block(26500, 26503)))
    assert fly.opts.ports.for_run(1).vehicle_port == 26510


def test_jobs_run_in_parallel_workers_with_the_serial_results(tmp_path):
    kw = dict(latencies=[LatencyChoice(fixed_ms=45), LatencyChoice(fixed_ms=90)], zero_latency=True)
    serial = compare(_spec(), ["none", "kf", "pvtpp-m"], tmp_path / "a", run_fn=toy_run, jobs=1, **kw)
    para = compare(_spec(), ["none", "kf", "pvtpp-m"], tmp_path / "b", run_fn=toy_run, jobs=2, **kw)
    assert serial == para
    for name in ("comparison.csv", "comparison.md", "recovery.csv", "recovery.md"):
        assert (tmp_path / "a" / name).read_text() == (tmp_path / "b" / name).read_text()
    # the zero-latency reference flew too, as the last run, and in a worker process
    with open(tmp_path / "b" / "recovery.csv") as f:
        rows = {r["run"]: r for r in csv.DictReader(f)}
    assert list(rows)[-1] == "none@0ms" and len(rows) == 7
    assert rows["kf@90ms"]["recovery"] == "0.5" and rows["none@45ms"]["recovery"] == "0.0"
    assert float(rows["pvtpp-m@45ms"]["recovery"]) == pytest.approx(0.8)
    assert rows["none@0ms"]["recovery"] == "" and rows["none@0ms"]["cle_mean_px"] == "2.0"
    back = {r["run"]: r["recovery"] for r in read_recovery(tmp_path / "b")}
    assert back["kf@45ms"] == pytest.approx(0.5) and back["none@0ms"] is None


def test_no_zero_latency_flies_only_the_grid(tmp_path):
    seen = []

    def run(req):
        seen.append(req.out_dir.name)
        return toy_run(req)

    compare(_spec(), ["none", "pvtpp-m"], tmp_path, run_fn=run)
    assert seen == ["none@45ms", "pvtpp-m@45ms"] and not (tmp_path / "recovery.md").exists()
    assert zero_latency_spec(_spec()).latency_spec.fixed_ms == 0.0


def test_recovery_formula_and_undefined_cases():
    assert recovery(10.0, 4.0, 2.0) == pytest.approx(0.75)
    assert recovery(10.0, 12.0, 2.0) == pytest.approx(-0.25)  # worse than no compensation
    assert recovery(2.0, 1.0, 2.0) is None  # latency cost nothing: undefined
    assert recovery(None, 1.0, 2.0) is None and recovery(10.0, None, 2.0) is None


def test_wrong_object_time_counts_in_view_frames_without_overlap(tmp_path):
    truth = _truth(30, oov=range(20, 25))
    lines = _log_lines(truth, 2, 0.0)
    for i in (4, 5):  # frames 8..11 were tracked 500 px off: another object
        rec = json.loads(lines[i])
        rec["box_xywh"][0] += 500.0
        lines[i] = json.dumps(rec)
    recs = records_of(_write_log(tmp_path / "f.jsonl", lines))
    pairs = pair_frames(truth, recs, truth[0].box)
    wrong = wrong_object_time(pairs)
    # each output is used from its t_done (2 frames later) to the next one's: frames 10..13
    assert wrong.frames == 4 and wrong.time_s == pytest.approx(4 / 30)
    assert wrong.ratio == pytest.approx(4 / 25)
    # frames 20..24 (out of view) and the frames without an estimate after them do not count
    assert all(not p.truth.in_view or p.estimate is None or p.iou > 0 for p in pairs[14:])


def test_recovery_rows_read_the_wrong_object_time_from_the_run_files(tmp_path):
    truth = _truth(30)
    run = tmp_path / "none@45ms"
    run.mkdir()
    with TruthWriter(run / "ground_truth.jsonl") as w:
        for t in truth:
            w.write(t)
    lines = _log_lines(truth, 2, 0.0)
    rec = json.loads(lines[3])
    rec["box_xywh"][1] += 300.0
    lines[3] = json.dumps(rec)
    _write_log(run / "flight_log.jsonl", lines)
    s = {
        "cle_mean_px": 9.0,
        "frames": {"eval_first": 0, "eval_last": 29},
        "acquisition": {"frame_index": 0, "box_xywh": list(truth[0].box.to_xywh())},
    }
    zero = zero_latency_spec(_spec())
    rows = recovery_rows([(_spec(), run, s), (zero, tmp_path / "none@0ms", {"cle_mean_px": 3.0})], "none@0ms")
    assert rows[0]["wrong_object_frames"] == 2 and rows[0]["recovery"] == 0.0
    assert rows[1]["wrong_object_frames"] is None  # no files: unknown, not zero


def test_re_acquisitions_and_in_frame_are_columns_of_the_comparison_recovery_and_grid_tables(tmp_path):
    from benchmarks.manoeuvre_grid import cell_rows

    def run(req: RunRequest):
        s = toy_run(req)
        s["reacquired_events"] = 2 if req.spec.predictor.name == "kf" else 0
        s["target_in_frame_ratio"] = 0.75
        return s

    compare(_spec(), ["none", "kf"], tmp_path, run_fn=run, zero_latency=True)
    with open(tmp_path / "comparison.csv") as f:
        table = {r["predictor"]: r for r in csv.DictReader(f)}
    assert table["kf"]["reacquired_events"] == "2" and table["none"]["reacquired_events"] == "0"
    assert {r["run"]: r["reacquired_events"] for r in read_recovery(tmp_path)}["kf@45ms"] == "2"
    grid = {r["predictor"]: r for r in cell_rows("m", "default", tmp_path)}
    assert grid["kf"]["reacquired_events"] == 2 and grid["kf"]["target_in_frame_ratio"] == 0.75
    assert table["none"]["target_in_frame_ratio"] == "0.75"
