"""The landing wait ends at touchdown, or early with the reason, never after sitting out its budget."""

import json

import pytest

from missions.landing import LandingWatch


def _descend(watch: LandingWatch, alt0_m: float, rate_m_s: float, dt_s: float = 0.05):
    t = watch.start_t_s
    while True:
        t += dt_s
        alt = max(alt0_m - rate_m_s * max(t - watch.start_t_s - 0.5, 0.0), 0.0)  # 0.5 s to start
        v = watch.update(t, alt, None)
        if v.done:
            return t - watch.start_t_s, v


def test_the_descent_from_25_m_at_the_land_speed_ends_landed_when_the_budget_allows_it():
    waited, v = _descend(LandingWatch(start_t_s=100.0, budget_s=60.0), 25.0, 0.7)
    assert v.landed and v.note is None
    assert waited < 0.5 + 25.0 / 0.7 + 0.1  # no longer than the landing itself


def test_a_budget_shorter_than_the_descent_stops_early_with_the_reason():
    waited, v = _descend(LandingWatch(start_t_s=0.0, budget_s=30.0), 25.0, 0.7)
    assert not v.landed
    assert waited < 3.0  # told at once, not after 30 s
    assert "needs about 36 s, over the 30 s land wait" in v.note


def test_a_vehicle_that_does_not_descend_is_reported_after_the_settle_time():
    waited, v = _descend(LandingWatch(start_t_s=0.0, budget_s=60.0), 25.0, 0.0)
    assert not v.landed and waited < 3.0
    assert "not descending (altitude 25.0 m" in v.note


def test_on_ground_from_the_autopilot_counts_as_landed():
    v = LandingWatch(start_t_s=0.0, budget_s=60.0).update(1.0, 3.0, 1)
    assert v.done and v.landed


@pytest.mark.slow
def test_the_library_follow_car_mission_lands(tmp_path):
    """Issue 17 acceptance: a real flight (gt-noise, 2 s follow) waits out the descent, no longer."""
    from missions.demo import library_spec_path
    from missions.launch import RunnerOptions, RunnerPorts
    from missions.runner import run_mission
    from missions.spec import load_spec, validate_spec

    path = library_spec_path("follow-car")
    spec = validate_spec(
        load_spec(path, ["duration_s=2", "tracker.name=gt-noise", "predictor.name=none"]), str(path)
    )
    res = run_mission(spec, tmp_path, RunnerOptions(ports=RunnerPorts.block(14990, 17699)))
    assert res.exit_code == 0, res.failure
    assert res.summary["landed"] is True and res.summary["landing_note"] is None
    phases = {p["phase"]: p["sim_t_s"] for p in json.loads((tmp_path / "run.json").read_text())["phases"]}
    landing_s = phases["landed"] - phases["land"]
    assert landing_s < 25.0 / 0.7 + 2.0  # the descent from 25 m at the land speed, not a fixed wait
