"""Set-ups shared by several test modules (session-scoped: flown once per test run)."""

from __future__ import annotations

from pathlib import Path

import pytest

#: simulated seconds of the follow phase of the shared follow-car flights
FOLLOW_CAR_FOLLOW_S = 8.0

#: Test folders whose tests bind loopback ports, many of them fixed ones, or start the simulator
#: and the companion. Under pytest-xdist (``make test`` runs ``-n 2``) they are one work unit,
#: which one worker runs test after test as a serial run does, so no two of them hold a port at
#: once; the other folders (networks, training, rendering, the benchmark: no sockets) are shared
#: out, a module at a time, to the workers beside it. A new test that opens a socket goes into one
#: of these folders.
SOCKET_TEST_DIRS = (
    "tests/companion",
    "tests/docs",
    "tests/flight_sim/vehicle",
    "tests/missions",
    "tests/onboard",
)


def work_unit(nodeid: str) -> str:
    """The work unit of a test (its id relative to the repository): ``sockets`` for the folders of
    :data:`SOCKET_TEST_DIRS`, else its module."""
    module = nodeid.split("::", 1)[0]
    if any(module.startswith(d + "/") for d in SOCKET_TEST_DIRS):
        return "sockets"
    return module


@pytest.hookimpl(optionalhook=True)  # a hook of pytest-xdist, which the onboard run has not
def pytest_xdist_make_scheduler(config, log):
    """Schedule by :func:`work_unit`: xdist's own ``--dist loadgroup`` cannot be used, its
    group marks are lost with pytest 9 (it renames ``item._nodeid``, which pytest 9 no longer
    reads), and the socket tests would run side by side."""
    from xdist.scheduler import LoadScopeScheduling

    class SocketTestsTogether(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return work_unit(nodeid)

    return SocketTestsTogether(config, log)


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
