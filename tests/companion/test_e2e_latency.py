"""Issue 7 acceptance, against ``flight-sim serve`` in lockstep: the latency-aware CLE of the box
the controller used is lower with ``pvtpp-m`` than with ``none`` at the emulated 45 ms profile.

Real processes (the sim and ``companion run``), the project's default tracker and predictor, the
``follow-car-v1`` road (gusty crosswind, a light gimbal that shakes 0.75 deg RMS): the image moves
several pixels a frame, so the tracker's latency shows. (With a perfect gimbal the closed loop
keeps the car within ~0.2 px/frame and neither predictor has anything to win: docs/companion.md.)
The flights are the session's follow-car missions (``tests/conftest.py``), which the missions'
acceptance reads too: flown once, not once per module.
"""

from __future__ import annotations

import pytest

from pvtpp.records.flightlog import read_flight_log


def _used_cle(log):
    recs = read_flight_log(log).records
    cle = [r.cle_pred_px for r in recs if r.cle_pred_px is not None]
    assert len(cle) > 100
    return sum(cle) / len(cle), sum(c <= 20.0 for c in cle) / len(cle), recs


@pytest.fixture(scope="module")
def flights(follow_car_flights):
    """The companion's flight logs of the session's follow-car missions (tests/conftest.py: the
    real processes, 8 s of follow, tracker started on the ground-truth box by the ground station)."""
    return {name: _used_cle(follow_car_flights[name] / "flight_log.jsonl") for name in ("none", "pvtpp-m")}


def test_pvtpp_m_lowers_the_cle_at_45ms(flights):
    (none, none_dp, _), (pm, pm_dp, _) = flights["none"], flights["pvtpp-m"]
    assert pm < none, f"pvtpp-m {pm:.2f} px vs none {none:.2f} px"
    assert pm_dp >= none_dp


def test_the_target_stays_centred_and_tracked(flights):
    for name, (_, _, recs) in flights.items():
        assert all(r.status == "ACTIVE" for r in recs[5:]), name
        off = [
            ((g[0] + g[2] / 2 - 320) ** 2 + (g[1] + g[3] / 2 - 240) ** 2) ** 0.5
            for g in (r.gt_pred_xywh for r in recs if r.gt_pred_xywh is not None)
        ]
        assert sum(off) / len(off) < 40.0, name
