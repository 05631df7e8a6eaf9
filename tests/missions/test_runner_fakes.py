"""The runner against small stand-in processes (real MAVLink and zenoh on loopback, fake physics)."""

import json

from missions.launch import RunnerOptions, RunnerPorts
from missions.records import read_flight, read_truth
from missions.report import compute_summary
from missions.runner import run_mission
from missions.spec import ControlSpec, LatencyChoice, MissionSpec, PredictorSpec, TrackerSpec
from pvtpp.types import Box


def _spec(**kw):
    base = dict(
        name="fake",
        duration_s=1.0,
        scenario="fake-v0",
        tracker=TrackerSpec("fake"),
        latency=LatencyChoice(fixed_ms=70.0),
        predictor=PredictorSpec("none"),
        control=ControlSpec(standoff_m=20.0, altitude_m=3.0),
        clock="realtime",  # the stand-ins do not implement the lockstep protocol
    )
    base.update(kw)
    return MissionSpec(**base)


def _opts(base, zport, **kw):
    return RunnerOptions(
        ports=RunnerPorts.block(base, zport),
        sim_module="tests.missions.fake_procs",
        companion_module="tests.missions.fake_procs",
        connect_timeout_s=30.0,
        stall_timeout_s=20.0,
        stop_timeout_s=3.0,
        **kw,
    )


def test_full_mission_with_stand_ins(tmp_path):
    res = run_mission(_spec(duration_s=2.0), tmp_path, _opts(14810, 17660))
    assert res.exit_code == 0, res.summary
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["failure"] is None and s["landed"] is True
    assert s["acquisition"]["frame_index"] > 0
    # the summary agrees with an independent recomputation from the two files
    truth = read_truth(tmp_path / "ground_truth.jsonl")
    recs, _ = read_flight(tmp_path / "flight_log.jsonl")
    assert len(recs) > 5
    acq = s["acquisition"]["frame_index"]
    assert s["frames"]["eval_first"] == acq
    n_eval = s["frames"]["evaluated"]
    assert 55 <= n_eval <= 65  # 2 s of 30 fps frames
    again, pairs = compute_summary(
        truth,
        recs,
        init_box=Box.from_xywh(s["acquisition"]["box_xywh"]),
        eval_frames=(acq, s["frames"]["eval_last"]),
        standoff_m=20.0,
    )
    # the fake reports gt + 4 px of the frame it started: every raw-paired frame is >= 4 px off
    raw = [p.cle_px for p in pairs if p.source == "raw"]
    assert raw and min(raw) >= 4.0 - 1e-9 and max(raw) < 12.0
    for key in ("cle_mean_px", "cle_median_px", "dp20", "auc", "lost_events", "follow_distance_rmse_m"):
        assert again[key] == s[key], key
    run = json.loads((tmp_path / "run.json").read_text())
    assert [p["phase"] for p in run["phases"]][:6] == [
        "connect",
        "arm",
        "takeoff",
        "acquire",
        "acquiring",
        "follow",
    ]
    assert all(p["how"] == "sigint" and not p["unexpected"] for p in run["processes"])
    assert (tmp_path / "cle.png").stat().st_size > 1000 and (tmp_path / "trajectory.png").exists()


def test_companion_crash_is_reported_and_summary_still_written(tmp_path, monkeypatch):
    monkeypatch.setenv("FAKE_COMPANION_CRASH_AFTER", "4")
    res = run_mission(_spec(duration_s=30.0), tmp_path, _opts(14820, 17661))
    assert res.exit_code == 1
    f = res.failure
    assert f["kind"] == "process-exited" and f["process"] == "companion" and f["returncode"] == 3
    assert f["phase"] == "follow"
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["failure"] == f
    # what was flown before the crash is still scored
    assert s["frames"]["processed"] == 4 and s["cle_mean_px"] is not None
    run = json.loads((tmp_path / "run.json").read_text())
    comp = next(p for p in run["processes"] if p["name"] == "companion")
    assert comp["unexpected"] and comp["returncode"] == 3
    sim = next(p for p in run["processes"] if p["name"] == "flight-sim")
    assert sim["how"] == "sigint"


def test_missing_processes_fail_with_a_clear_message(tmp_path):
    opts = RunnerOptions(
        ports=RunnerPorts.block(14830, 17662),
        sim_module="tests.missions.no_such_module",
        companion_module="tests.missions.no_such_module",
        stop_timeout_s=2.0,
    )
    res = run_mission(_spec(), tmp_path, opts)
    assert res.exit_code == 1 and res.failure["kind"] == "process-exited"
    assert res.failure["process"] in ("flight-sim", "companion")
    assert "No module named" in (tmp_path / "flight_sim.log").read_text()
    # the child's last word is in the failure: why it could not start
    assert "No module named tests.missions.no_such_module" in res.failure["message"]


def test_ports_in_the_ephemeral_range_are_named(tmp_path):
    from missions.launch import ephemeral_port_range, ports_at_risk

    f = tmp_path / "ip_local_port_range"
    f.write_text("32768\t60999\n")
    assert ephemeral_port_range(f) == (32768, 60999)
    assert ports_at_risk(RunnerPorts.block(48000, 48005), (32768, 60999)) == [48000, 48001, 48002, 48005]
    assert ports_at_risk(RunnerPorts.block(14540, 17661), (32768, 60999)) == []
    assert ports_at_risk(RunnerPorts.block(48000, 7447), None) == []
    f.write_text("garbage")
    assert ephemeral_port_range(f) is None and ephemeral_port_range(tmp_path / "absent") is None


def test_a_temporarily_rejected_track_is_sent_again(tmp_path, monkeypatch):
    """The companion answers TEMPORARILY_REJECTED until it has video: the GCS sends it again."""
    monkeypatch.setenv("FAKE_COMPANION_REJECT_TRACKS", "2")
    res = run_mission(_spec(duration_s=1.0), tmp_path, _opts(14845, 17667))
    assert res.exit_code == 0, res.summary
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["failure"] is None and s["frames"]["processed"] > 3


def test_a_track_rejected_every_time_fails_the_mission(tmp_path, monkeypatch):
    monkeypatch.setenv("FAKE_COMPANION_REJECT_TRACKS", "99")
    res = run_mission(_spec(duration_s=1.0), tmp_path, _opts(14850, 17668))
    assert res.exit_code != 0
    assert "TRACK_RECTANGLE refused (MAV_RESULT 1)" in res.summary["failure"]["message"]
    assert "no video frame yet" in res.summary["failure"]["message"]
