"""``camera_while_landing: false`` (``--no-camera-while-landing``): the simulator's camera pauses in a
landing descent and resumes when the descent is left; by default it renders throughout."""

import pytest

from flight_sim.autopilot import FlightMode


def _frames_over(srv, steps: int) -> int:
    """Frames published while emitting the next ``steps`` physics steps (telemetry goes out too)."""
    before = srv.stats.frames
    start = srv.vehicle.step_index
    for step in range(start, start + steps):
        srv._emit(step)
    return srv.stats.frames - before


@pytest.mark.parametrize("while_landing", [True, False])
def test_camera_pauses_only_in_the_landing_descent(while_landing):
    from flight_sim.serve import ServeConfig, SimServer

    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v1",
            mode="lockstep",
            mavlink=("udpout:127.0.0.1:14668",),
            zenoh_listen=("tcp/127.0.0.1:17528",),
            camera_while_landing=while_landing,
        )
    )
    try:
        period = srv.tb.physics_hz // 30  # one camera period of physics steps (30 fps)
        ap = srv.vehicle.autopilot
        assert not ap.landing
        assert _frames_over(srv, 3 * period) == 3
        ap.mode = FlightMode.LAND  # as MAV_CMD_NAV_LAND leaves it
        assert ap.landing and ap.landed_state == (4 if ap.in_air else 1)
        assert _frames_over(srv, 3 * period) == (3 if while_landing else 0)
        ap.mode = FlightMode.HOLD  # the descent left (a new mode commanded): the camera resumes
        assert _frames_over(srv, 3 * period) == 3
    finally:
        srv.close()


def test_missions_pause_the_camera_in_lockstep_landings_only(tmp_path):
    from missions.launch import RunnerOptions, RunnerPorts, sim_argv
    from missions.spec import load_spec

    spec = load_spec("missions/library/follow-car.yaml")
    ports = RunnerPorts()
    assert "--no-camera-while-landing" in sim_argv(spec, ports, tmp_path, RunnerOptions())
    for opts in (RunnerOptions(camera_while_landing=True), RunnerOptions(video=True)):
        assert "--no-camera-while-landing" not in sim_argv(spec, ports, tmp_path, opts)
    import dataclasses

    realtime = dataclasses.replace(spec, clock="realtime")
    assert "--no-camera-while-landing" not in sim_argv(realtime, ports, tmp_path, RunnerOptions())
