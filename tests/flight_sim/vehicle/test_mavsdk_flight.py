"""Acceptance: MAVSDK (4.x native API) flies `flight-sim serve --realtime` over loopback UDP."""

import subprocess
import sys
import time

import pytest

PORT = 14601


@pytest.fixture(params=["px4", "ardupilot"])
def serve_process(request):
    port = PORT if request.param == "px4" else PORT + 10
    proc = subprocess.Popen(
        [
            sys.executable, "-m", "flight_sim.cli", "serve", "--realtime", "--no-camera",
            "--autopilot", request.param, "--mavlink", f"udpout:127.0.0.1:{port}", "--duration", "90",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )  # fmt: skip
    try:
        yield request.param, port, proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _wait(pred, timeout_s, what):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        value = pred()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def test_mavsdk_arm_takeoff_offboard_forward_land(serve_process):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action.action import Action
    from mavsdk.plugins.offboard.offboard import Offboard, VelocityBodyYawspeed
    from mavsdk.plugins.telemetry.telemetry import Telemetry

    autopilot, port, _ = serve_process
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = sdk.first_autopilot(20.0)
        assert system is not None, "MAVSDK found no autopilot"
        assert system.autopilot_type().name == {"px4": "PX4", "ardupilot": "ARDUPILOT"}[autopilot]
        action, tel, offboard = Action(system), Telemetry(system), Offboard(system)
        _wait(lambda: tel.health_all_ok() if hasattr(tel, "health_all_ok") else True, 10, "health ok")
        action.set_takeoff_altitude(5.0)
        action.arm()
        _wait(tel.armed, 5, "armed")
        action.takeoff()
        _wait(lambda: tel.position_velocity_ned().position.down_m < -4.0, 20, "climb to 5 m")
        _wait(tel.in_air, 5, "in_air")
        start = tel.position_velocity_ned().position
        offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
        time.sleep(0.3)  # proof-of-life stream before OFFBOARD, as PX4 requires
        offboard.start()
        offboard.set_velocity_body(VelocityBodyYawspeed(2.0, 0.0, 0.0, 0.0))
        # heading is north: body-forward at 2 m/s shows up as northward motion in LOCAL_POSITION_NED
        _wait(lambda: tel.position_velocity_ned().position.north_m - start.north_m > 5.0, 15, "5 m forward")
        assert offboard.is_active(), "offboard dropped out although setpoints were streaming"
        moved = tel.position_velocity_ned()
        assert abs(moved.position.east_m - start.east_m) < 1.0
        assert abs(moved.velocity.north_m_s - 2.0) < 0.5
        offboard.stop()
        action.land()
        _wait(lambda: not tel.in_air(), 30, "landing")
        _wait(lambda: not tel.armed(), 10, "auto-disarm after landing")
        landed = tel.position_velocity_ned().position
        assert landed.down_m > -0.3
    finally:
        sdk.destroy()
