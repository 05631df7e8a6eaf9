import math

import pytest

from flight_sim.autopilot import Autopilot, FlightMode, Setpoint
from flight_sim.dynamics import MultirotorDynamics, RotorCommand
from flight_sim.scene.scenarios import WindSpec


def _hover(d):
    h = d.hover_thrust_per_rotor_n
    return RotorCommand((h, h, h, h))


def test_rests_on_ground_and_hover_thrust_balances_weight():
    d = MultirotorDynamics(300)
    for _ in range(300):
        s = d.step(RotorCommand((0.0, 0.0, 0.0, 0.0)))
    assert s.on_ground and abs(s.down_m) < 0.01
    air = MultirotorDynamics(300, start_ned_m=(0.0, 0.0, -10.0))
    for _ in range(300):
        s = air.step(_hover(air))
    assert abs(s.down_m - -10.0) < 0.05 and abs(s.v_down_m_s) < 0.05  # hover: no drift in 1 s
    h = air.hover_thrust_per_rotor_n * 1.2
    for _ in range(300):
        s = air.step(RotorCommand((h, h, h, h)))
    assert s.v_down_m_s < -1.5  # 20 % extra thrust climbs (~ +2 m/s^2)


def test_yaw_torque_from_rotor_spin_directions():
    d = MultirotorDynamics(300, start_ned_m=(0.0, 0.0, -10.0))
    h = d.hover_thrust_per_rotor_n
    for _ in range(150):  # rotors 1, 2 (CCW) faster: reaction torque yaws the nose right
        s = d.step(RotorCommand((h * 1.1, h * 1.1, h * 0.9, h * 0.9)))
    assert s.yaw_rate_rad_s > 0.05
    assert abs(s.roll_rate_rad_s) < 1e-3 and abs(s.pitch_rate_rad_s) < 1e-3


def test_same_seed_same_trajectory_and_gusts_matter():
    def fly(seed, gust):
        d = MultirotorDynamics(300, start_ned_m=(0.0, 0.0, -10.0), wind=WindSpec((3.0, 0.0), gust), seed=seed)
        for _ in range(600):
            s = d.step(_hover(d))
        return s

    a, b = fly(1, 1.0), fly(1, 1.0)
    assert a == b
    assert fly(2, 1.0) != a
    calm = fly(1, 0.0)
    assert calm.v_north_m_s > 0.3  # mean wind pushes the uncontrolled vehicle downwind (north)


def test_non_finite_command_is_refused():
    d = MultirotorDynamics(300)
    with pytest.raises(ValueError, match="rotor 2"):
        d.step(RotorCommand((1.0, math.nan, 1.0, 1.0)))


def _airborne(profile="px4"):
    d = MultirotorDynamics(300, start_ned_m=(0.0, 0.0, -10.0))
    ap = Autopilot(profile)
    ap.start_airborne(d.state)
    return d, ap


def _run(d, ap, seconds, setpoint=None, every=15):
    s = d.state
    for i in range(round(seconds * 300)):
        if setpoint is not None and i % every == 0:
            ap.submit_setpoint(Setpoint(s.t_ns, **setpoint))
        s = d.step(ap.update(s))
    return s


def test_velocity_setpoint_flown_and_speed_limited():
    d, ap = _airborne()
    sp = {"velocity_ned_m_s": (20.0, 0.0, 0.0), "yaw_rate_rad_s": 0.0}
    ap.submit_setpoint(Setpoint(d.state.t_ns, **sp))
    ap.set_mode(FlightMode.OFFBOARD, d.state)
    s = _run(d, ap, 6.0, sp)
    assert abs(s.v_north_m_s - ap.limits.max_speed_xy_m_s) < 0.6  # capped at 12 m/s
    assert abs(s.down_m - -10.0) < 0.5


def test_px4_setpoint_loss_falls_back_to_hold():
    d, ap = _airborne("px4")
    sp = {"velocity_ned_m_s": (3.0, 0.0, 0.0), "yaw_rate_rad_s": 0.0}
    ap.submit_setpoint(Setpoint(d.state.t_ns, **sp))
    ap.set_mode(FlightMode.OFFBOARD, d.state)
    _run(d, ap, 3.0, sp)
    s = _run(d, ap, 4.0)  # setpoints stop
    assert ap.mode is FlightMode.HOLD
    assert abs(s.v_north_m_s) < 0.3


def test_ardupilot_guided_timeout_stops_but_stays_guided():
    d, ap = _airborne("ardupilot")
    ap.set_mode(FlightMode.OFFBOARD, d.state)
    sp = {"velocity_ned_m_s": (0.0, 3.0, 0.0), "yaw_rate_rad_s": 0.0}
    s = _run(d, ap, 2.0, sp)
    assert s.v_east_m_s > 2.0
    s = _run(d, ap, 2.0)  # within GUID_TIMEOUT (3 s): keeps going
    assert s.v_east_m_s > 2.0
    s = _run(d, ap, 4.0)
    assert ap.mode is FlightMode.OFFBOARD and abs(s.v_east_m_s) < 0.3


def test_px4_offboard_needs_stream():
    from flight_sim.autopilot import CommandRejected

    d, ap = _airborne("px4")
    with pytest.raises(CommandRejected) as exc:
        ap.set_mode(FlightMode.OFFBOARD, d.state)
    assert exc.value.result == 1  # TEMPORARILY_REJECTED


def test_rtl_climbs_returns_lands_and_disarms():
    d = MultirotorDynamics(300, start_ned_m=(30.0, -20.0, -6.0))
    ap = Autopilot("px4")
    ap.start_airborne(d.state)
    ap.set_mode(FlightMode.RTL, d.state)
    s = d.state
    min_down = 0.0
    for _ in range(300 * 60):
        s = d.step(ap.update(s))
        min_down = min(min_down, s.down_m)
        if not ap.armed:
            break
    assert not ap.armed and s.on_ground
    assert min_down < -ap.limits.rtl_alt_m + 0.7  # climbed to the return altitude first
    assert math.hypot(s.north_m, s.east_m) < 1.0  # landed at home


def test_reposition_and_takeoff_land_cycle():
    from flight_sim.autopilot import CommandRejected

    d = MultirotorDynamics(300)
    ap = Autopilot("px4")
    with pytest.raises(CommandRejected):
        ap.takeoff(d.state, 5.0)  # not armed
    ap.arm(d.state)
    ap.takeoff(d.state, 5.0)
    s = _run(d, ap, 6.0)
    assert ap.mode is FlightMode.HOLD and abs(s.down_m - -5.0) < 0.3
    with pytest.raises(CommandRejected):
        ap.disarm(s)  # in the air, not forced
    ap.reposition(s, 15.0, 5.0, -8.0)
    s = _run(d, ap, 12.0)
    assert math.dist((s.north_m, s.east_m, s.down_m), (15.0, 5.0, -8.0)) < 0.5
    ap.land(s)
    s = _run(d, ap, 15.0)
    assert not ap.armed and s.on_ground and math.hypot(s.north_m - 15.0, s.east_m - 5.0) < 0.5


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_a_landing_descends_fast_up_high_and_at_the_land_speed_near_the_ground(profile):
    """PX4: MPC_Z_VEL_MAX_DN above MPC_LAND_ALT1 (10 m), MPC_LAND_SPEED under MPC_LAND_ALT2 (5 m),
    linear between; ArduPilot: WPNAV_SPEED_DN above LAND_ALT_LOW (10 m), LAND_SPEED under it."""
    d = MultirotorDynamics(300, start_ned_m=(0.0, 0.0, -25.0))
    ap = Autopilot(profile)
    ap.start_airborne(d.state)
    ap.land(d.state)
    lim = ap.limits
    s = d.state
    rate_at: dict[float, float] = {}
    for _ in range(300 * 60):
        s = d.step(ap.update(s))
        for h in (18.0, 7.5, 3.0):
            if h not in rate_at and -s.down_m < h:
                rate_at[h] = s.v_down_m_s
        if not ap.armed:
            break
    assert not ap.armed and s.on_ground
    landed_s = s.t_ns / 1e9
    assert rate_at[18.0] == pytest.approx(lim.max_speed_down_m_s, abs=0.1)
    assert rate_at[3.0] == pytest.approx(lim.land_speed_m_s, abs=0.05)
    if profile == "px4":  # halfway between the two heights: halfway between the two speeds
        assert rate_at[7.5] == pytest.approx((lim.land_speed_m_s + lim.max_speed_down_m_s) / 2, abs=0.1)
    else:
        assert rate_at[7.5] == pytest.approx(lim.land_speed_m_s, abs=0.1)
    # 15 m fast, the rest at the land speed or faster: well under the 25 m at the land speed (35.7 s)
    assert landed_s < 15.0 / lim.max_speed_down_m_s + 10.0 / lim.land_speed_m_s + 2.0
    assert landed_s < 25.0 / lim.land_speed_m_s - 8.0
