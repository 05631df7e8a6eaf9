"""End to end against ``flight-sim serve`` in lockstep (slow): real sim, real tracker, real predictor.

The sim and the companion run as separate processes, exactly as a user starts them; the flight
log's live ground truth shows whether the target stayed near the image centre, the telemetry
whether the vehicle followed, and a second run whether lockstep is bit-for-bit reproducible.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pvtpp.records.flightlog import read_flight_log
from tests.lockstep_pair import fly_pair

pytestmark = pytest.mark.slow


def fly(
    tmp: Path,
    name: str,
    zport: int,
    mport: int,
    predictor: str = "pvtpp-m",
    seconds: float = 6.0,
    scenario: str = "follow-car-v0",
    tracker: str = "opencv-mil",
) -> Path:
    log = tmp / f"{name}.jsonl"
    fly_pair(
        ["serve", "--lockstep", "--scenario", scenario,
         "--mavlink", f"udpout:127.0.0.1:{mport}", "--zenoh-listen", f"tcp/127.0.0.1:{zport}",
         "--lockstep-participant", "companion", "--duration", str(seconds)],
        ["run", "--lockstep",
         "--vehicle", f"udpin:127.0.0.1:{mport}", "--camera", f"zenoh://127.0.0.1:{zport}",
         "--gcs", f"udpout:127.0.0.1:{mport + 1}", "--log", str(log),
         "--set", f"tracking.tracker={tracker}", "--set", f"tracking.predictor={predictor}",
         "--set", "tracking.latency=xavier-siamrpn-mobile", "--set", "tracking.init_from_ground_truth=true",
         "--set", "lockstep.timeout_s=30"],
        companion_timeout_s=300,
        sim_timeout_s=120,
    ).check()  # fmt: skip
    return log


def test_lockstep_flight_keeps_the_target_centred_follows_and_reproduces(tmp_path):
    a = fly(tmp_path, "a", 17631, 14765)
    b = fly(tmp_path, "b", 17632, 14767)
    # the header holds the run's config (its ports differ); every record must be identical
    assert a.read_bytes().split(b"\n")[1:] == b.read_bytes().split(b"\n")[1:], "lockstep runs differ"
    log = read_flight_log(a)
    rec = [r for r in log.records if r.gt_pred_xywh is not None]
    assert len(rec) > 100
    w, h = 640, 480  # the sim's default camera
    off = [
        ((g[0] + g[2] / 2 - w / 2) ** 2 + (g[1] + g[3] / 2 - h / 2) ** 2) ** 0.5
        for g in (r.gt_pred_xywh for r in rec)
    ]
    assert sum(off) / len(off) < 30.0, "the target drifted away from the image centre"
    assert max(off[len(off) // 2 :]) < 80.0
    assert all(r.status == "ACTIVE" for r in log.records[5:])
    north = [r.vehicle["north_m"] for r in log.records if r.vehicle.get("north_m") is not None]
    assert north[-1] - north[0] > 10.0, "the vehicle did not follow the car"
    cle = [r.cle_pred_px for r in rec if r.cle_pred_px is not None]
    assert sum(cle) / len(cle) < 15.0


def mean_used_cle(log: Path) -> float:
    cle = [r.cle_pred_px for r in read_flight_log(log).records if r.cle_pred_px is not None]
    assert len(cle) > 100
    return sum(cle) / len(cle)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "on the ideal-gimbal U-turn (follow-car-uturn-v0, MIL tracker) the closed loop keeps the car "
        "nearly still in the image, so there is little latency error to remove: used CLE pvtpp-m 9.28 "
        "vs none 8.60 px (measured 2026-12-14). The gain shows where the image moves: "
        "tests/companion/test_e2e_latency.py (follow-car-v1). Strict: this fails once it wins."
    ),
)
def test_pvtpp_m_beats_none_through_a_u_turn(tmp_path):
    """45 ms emulated latency, a car making a tight U-turn: the latency-aware CLE of the box the
    controller used is lower with pvtpp-m than with none. (Lockstep makes this deterministic. On
    the straight-road, stop-and-go and walking-person scenarios it does not hold with the MIL
    tracker: see docs/companion.md.)"""
    none = mean_used_cle(fly(tmp_path, "none", 17633, 14769, "none", 10.0, "follow-car-uturn-v0"))
    pvtpp = mean_used_cle(fly(tmp_path, "pvtpp", 17634, 14771, "pvtpp-m", 10.0, "follow-car-uturn-v0"))
    assert pvtpp < none, f"pvtpp-m {pvtpp:.2f} px vs none {none:.2f} px"
