"""Set-ups shared by several test modules (session-scoped: flown once per test run)."""

from __future__ import annotations

from pathlib import Path

import pytest

#: simulated seconds of the follow phase of the shared follow-car flights
FOLLOW_CAR_FOLLOW_S = 8.0


def _fly_follow_car(tmp_path_factory, predictor: str, i: int) -> Path:
    from missions.demo import library_spec_path
    from missions.launch import RunnerOptions, RunnerPorts
    from missions.runner import run_mission
    from missions.spec import load_spec, validate_spec

    path = library_spec_path("follow-car")
    spec = validate_spec(
        load_spec(path, [f"duration_s={FOLLOW_CAR_FOLLOW_S}", f"predictor.name={predictor}"]),
        str(path),
    )
    assert spec.latency_spec.profile == "xavier-siamrpn-mobile-v1" and spec.clock == "lockstep"
    assert spec.tracker.name == "siamrpn-tiny-adaptive-v1"  # the project's trained default tracker
    out = tmp_path_factory.mktemp(f"{predictor}-{i}")
    opts = RunnerOptions(ports=RunnerPorts.block(14870 + 5 * i, 17671 + i), land_timeout_sim_s=1.0)
    res = run_mission(spec, out, opts)
    assert res.exit_code == 0, (res.summary.get("failure"), (out / "companion.log").read_text()[-2000:])
    return out


@pytest.fixture(scope="session")
def follow_car_flights(tmp_path_factory) -> dict[str, Path]:
    """Three follow-car missions (real `flight-sim serve` and `companion run`, lockstep, the
    default tracker at the Xavier SiamRPN++ Mobile 45 ms profile, 8 s of follow): pvtpp-m twice
    (determinism) and none once (the comparison); their run folders. Read by the missions'
    acceptance (tests/missions/test_acceptance.py) and the companion's latency acceptance
    (tests/companion/test_e2e_latency.py)."""
    return {
        "pvtpp-m": _fly_follow_car(tmp_path_factory, "pvtpp-m", 0),
        "pvtpp-m-again": _fly_follow_car(tmp_path_factory, "pvtpp-m", 1),
        "none": _fly_follow_car(tmp_path_factory, "none", 2),
    }
