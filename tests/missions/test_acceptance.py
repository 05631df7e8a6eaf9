"""Issue 8 acceptance: real `flight-sim serve` and `companion run` processes, lockstep, loopback.

One set of flights (three short follow-car missions at the Xavier SiamRPN++ Mobile 45 ms profile,
flown once per session in tests/conftest.py and read by the companion's latency acceptance too):
pvtpp-m twice (determinism) and none once (the comparison).
"""

import json
import math
import statistics

import pytest

from missions.demo import library_spec_path
from missions.launch import RunnerOptions, RunnerPorts
from missions.records import read_flight, read_truth
from missions.runner import run_mission
from missions.spec import load_spec
from tests.conftest import FOLLOW_CAR_FOLLOW_S

FOLLOW_S = FOLLOW_CAR_FOLLOW_S


@pytest.fixture(scope="module")
def flights(follow_car_flights):
    """The session's follow-car flights (tests/conftest.py): pvtpp-m twice and none once."""
    return follow_car_flights


def _summary(d):
    return json.loads((d / "summary.json").read_text())


def test_summary_matches_the_flight_log(flights):
    d = flights["pvtpp-m"]
    s = _summary(d)
    assert s["failure"] is None and s["problems"] == [] and s["lockstep_sync_fallbacks"] == 0
    lo, hi = s["frames"]["eval_first"], s["frames"]["eval_last"]
    truth = {t.frame_index: t for t in read_truth(d / "ground_truth.jsonl")}
    recs, standalone = read_flight(d / "flight_log.jsonl")
    assert len(recs) > 50 and hi - lo + 1 == pytest.approx(FOLLOW_S * 30, abs=2)
    # independent recomputation: the estimate for frame i is what the companion knew before frame i+1
    init = s["acquisition"]["box_xywh"]
    cles = []
    forecasts = [
        (p.t_made_s, k, round(p.target_frame), p.box) for k, r in enumerate(recs) for p in r.forecasts
    ]
    # forecasts redrawn for each arriving frame's camera attitude (ego-motion compensation)
    assert len(standalone) > 100
    forecasts += [(p.t_made_s, len(recs) + j, round(p.target_frame), p.box) for j, p in enumerate(standalone)]
    for i in range(lo, hi + 1):
        nxt = truth[i + 1].t_s if i + 1 in truth else truth[i].t_s + 1 / 30
        fc = [f for f in forecasts if f[2] == i and f[0] < nxt - 1e-9 and f[3] is not None]
        raw = [r for r in recs if r.t_done_s < nxt - 1e-9]
        if fc:
            b = sorted(fc, key=lambda f: (f[0], f[1]))[-1][3]
        elif raw:
            b = max(raw, key=lambda r: r.t_done_s).box
        else:
            b = None
        g = truth[i].box
        if b is None:
            cx, cy = init[0] + init[2] / 2, init[1] + init[3] / 2
        else:
            cx, cy = b.cx_px, b.cy_px
        cles.append(math.hypot(cx - g.cx_px, cy - g.cy_px))
    assert s["cle_mean_px"] == pytest.approx(statistics.fmean(cles), rel=1e-9)
    assert s["cle_median_px"] == pytest.approx(statistics.median(cles), rel=1e-9)
    assert s["dp20"] == pytest.approx(sum(c <= 20 for c in cles) / len(cles))
    t_lo, t_hi = truth[lo].t_s, truth[hi].t_s
    lat = [(r.t_done_s - r.t_start_s) * 1000 for r in recs if t_lo - 1e-9 <= r.t_start_s <= t_hi + 1e-9]
    assert s["frames"]["processed"] == len(lat)
    assert s["latency_ms"]["median"] == pytest.approx(statistics.median(lat))
    # the emulated Xavier SiamRPN++ Mobile profile (~45 ms) plus the predictor's cost
    assert 40.0 < s["latency_ms"]["median"] < 70.0
    assert 0.0 < s["auc"] <= 1.0 and s["target_in_view_ratio"] == 1.0
    assert s["follow_distance_rmse_m"] is not None and s["follow_distance_rmse_m"] > 0.0
    # the vehicle keeps up with the 8 m/s car (a pure-P follower lagged ~20 m: RMSE 16.7 m here;
    # with the target-speed feed-forward 7.6 m, most of it the catch-up while the car accelerates)
    assert s["follow_distance_rmse_m"] < 10.0
    assert (d / "cle.png").exists() and (d / "trajectory.png").exists()


def test_same_spec_and_seed_give_identical_summaries(flights):
    a, b = flights["pvtpp-m"], flights["pvtpp-m-again"]
    assert _summary(a) == _summary(b)
    # and the companion's flight logs agree record for record (the header names its own paths)
    la = (a / "flight_log.jsonl").read_text().splitlines()[1:]
    lb = (b / "flight_log.jsonl").read_text().splitlines()[1:]
    assert la == lb and len(la) > 50
    # both runs ended at the ground station's last tick with every process ending by itself (the
    # simulator once the companion answered that tick, the companion once the simulator closed):
    # none was interrupted mid-tick
    for d in (a, b):
        run = json.loads((d / "run.json").read_text())
        assert [(p["name"], p["how"], p["returncode"]) for p in run["processes"]] == [
            ("flight-sim", "exited", 0),
            ("companion", "exited", 0),
        ]
        assert not any(p["unexpected"] for p in run["processes"])


def test_pvtpp_m_beats_no_compensation_at_45ms(flights):
    """Issue 8: on follow-car (gusty crosswind, a shaky light gimbal) at the 45 ms profile, pvtpp-m
    has the lower mean CLE and the higher DP@20 than the plain latest tracker box."""
    none, pm = _summary(flights["none"]), _summary(flights["pvtpp-m"])
    assert none["failure"] is None and pm["failure"] is None
    assert pm["cle_mean_px"] < none["cle_mean_px"]
    assert pm["dp20"] > none["dp20"]
    assert pm["auc"] > none["auc"]


def test_companion_killed_mid_mission_is_reported(tmp_path):
    """kill -9 the real companion during the follow phase of a lockstep flight."""
    import os
    import signal
    import threading
    import time

    from missions.procs import Supervisor

    path = library_spec_path("follow-car")
    spec = load_spec(path, ["duration_s=20", "tracker.name=opencv-mil-v1"])
    log_path = tmp_path / "flight_log.jsonl"

    def killer(sup: Supervisor):
        def run():
            t_end = time.monotonic() + 120
            while time.monotonic() < t_end:
                # frame records (not the forecast lines between them)
                if log_path.exists() and log_path.read_text().count('"t_done_s"') > 30:
                    os.kill(sup.children[1].pid, signal.SIGKILL)
                    return
                time.sleep(0.05)

        threading.Thread(target=run, daemon=True).start()

    opts = RunnerOptions(ports=RunnerPorts.block(14885, 17689), land_timeout_sim_s=1.0)
    res = run_mission(spec, tmp_path, opts, on_started=killer)
    assert res.exit_code == 1
    f = res.summary["failure"]
    assert isinstance(f.get("message", ""), str)  # the companion's last log line, if it wrote one
    rest = {k: v for k, v in f.items() if k != "message"}
    assert rest == {"kind": "process-exited", "process": "companion", "returncode": -9, "phase": "follow"}
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["failure"] == f and s["frames"]["processed"] >= 25 and s["cle_mean_px"] is not None
    assert s["frames"]["evaluated"] < 20 * 30  # scored up to where it was flown
