import math

import pytest

from flight_sim.gimbal import Gimbal, GimbalLimits, euler_to_quaternion, quaternion_to_euler

NAN = math.nan


def _run(g, seconds, vehicle_yaw=0.0, dt=1 / 300):
    for _ in range(round(seconds / dt)):
        g.step(dt, vehicle_yaw)


def test_first_order_response_and_rate_limit():
    g = Gimbal(GimbalLimits(tau_s=0.1, max_rate_deg_s=200.0), pitch_deg=0.0)
    g.set_pitchyaw(-10.0, NAN, NAN, NAN)
    _run(g, 0.1)  # one time constant: 1 - 1/e of the way
    assert -6.6 < g.pitch_deg < -6.1
    g = Gimbal(GimbalLimits(tau_s=0.1, max_rate_deg_s=60.0), pitch_deg=0.0)
    g.set_pitchyaw(-10.0, NAN, NAN, NAN)
    _run(g, 1.0)
    assert abs(g.pitch_deg - -10.0) < 0.01
    g.set_pitchyaw(-90.0, NAN, NAN, NAN)
    _run(g, 0.5)
    assert abs(g.pitch_deg - (-10.0 - 30.0)) < 1.0  # saturated at 60 deg/s
    assert abs(g.pitch_rate_deg_s - -60.0) < 0.5


def test_nan_semantics_and_limits():
    g = Gimbal(pitch_deg=-20.0)
    g.set_pitchyaw(NAN, 45.0, -10.0, NAN)  # pitch by rate, yaw by angle
    _run(g, 1.0)
    assert abs(g.yaw_deg - 45.0) < 0.01 and -31.0 < g.pitch_deg < -29.0
    g.set_pitchyaw(NAN, NAN, NAN, NAN)  # nothing set: axes keep doing what they did
    _run(g, 1.0)
    assert -41.0 < g.pitch_deg < -39.0
    g.set_pitchyaw(-200.0, 500.0, NAN, NAN)
    _run(g, 3.0)
    assert g.pitch_deg == pytest.approx(-90.0) and g.yaw_deg == pytest.approx(
        140.0
    )  # 500 wraps to 140, inside the yaw limits
    with pytest.raises(ValueError, match="infinite"):
        g.set_pitchyaw(math.inf, NAN, NAN, NAN)


def test_earth_frame_yaw_lock_counters_vehicle_turns():
    g = Gimbal()
    g.set_pitchyaw(NAN, 30.0, NAN, NAN, flags=16)  # YAW_LOCK: 30 deg in the earth frame
    _run(g, 1.0, vehicle_yaw=0.0)
    assert abs(g.yaw_deg - 30.0) < 0.01
    _run(g, 1.0, vehicle_yaw=50.0)
    assert abs(g.yaw_deg - -20.0) < 0.01 and abs(g.attitude.yaw_earth_deg - 30.0) < 0.01
    assert g.yaw_locked_to_earth


def test_quaternion_round_trip():
    q = euler_to_quaternion(0.0, math.radians(-40), math.radians(25))
    r, p, y = quaternion_to_euler(q)
    assert abs(r) < 1e-12 and abs(math.degrees(p) + 40) < 1e-9 and abs(math.degrees(y) - 25) < 1e-9
