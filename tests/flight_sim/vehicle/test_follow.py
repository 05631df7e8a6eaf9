"""Follow mode driven by FOLLOW_TARGET: PX4 (behind + above) in the model, ArduPilot over MAVLink."""

import math

from pymavlink.dialects.v20 import common as mavlink

from flight_sim.autopilot import Autopilot, FlightMode, TargetFix
from flight_sim.dynamics import MultirotorDynamics

from .conftest import wait_sim_s

HOME_LAT, HOME_LON, HOME_ALT = 47.397742, 8.545594, 488.0


def test_px4_follow_keeps_distance_behind_and_height_above():
    d = MultirotorDynamics(300, start_ned_m=(0.0, -10.0, -10.0))
    ap = Autopilot("px4")
    ap.start_airborne(d.state)
    s = d.state
    v = (0.0, 4.0, 0.0)  # target drives east at 4 m/s
    ap.submit_target_fix(TargetFix(s.t_ns, 0.0, 0.0, 0.0, v))
    ap.set_mode(FlightMode.FOLLOW, s)
    for i in range(300 * 15):
        if i % 30 == 0:  # FOLLOW_TARGET at 10 Hz
            t = s.t_ns / 1e9
            ap.submit_target_fix(TargetFix(s.t_ns, 0.0, v[1] * t, 0.0, v))
        s = d.step(ap.update(s))
    target_e = v[1] * s.t_ns / 1e9
    assert abs(s.east_m - (target_e - 8.0)) < 1.5, (s.east_m, target_e)
    assert abs(s.north_m) < 1.0 and abs(s.down_m - -8.0) < 0.5
    assert abs(s.v_east_m_s - 4.0) < 0.3
    assert abs(math.degrees(s.yaw_rad) - 90.0) < 10.0  # faces the target
    # the target goes silent: after the timeout the vehicle holds instead of flying on
    for _ in range(300 * 6):
        s = d.step(ap.update(s))
    assert abs(s.v_east_m_s) < 0.3


def test_ardupilot_follow_over_mavlink(realtime_sim):
    from pymavlink.dialects.v20.common import MAVLink

    srv, c = realtime_sim(14670, "ardupilot", scenario="follow-car-v0")  # airborne start at (-20, 0, -25)
    M = mavlink
    tgt = MAVLink(c.conn, srcSystem=2, srcComponent=1)  # FOLLOW_TARGET under its own sysid
    own = MAVLink(c.conn, srcSystem=1, srcComponent=191)

    def fix(mav, north_m):
        lat = HOME_LAT + math.degrees(north_m / 6_378_137.0)
        mav.follow_target_send(
            0,
            3,
            round(lat * 1e7),
            round(HOME_LON * 1e7),
            HOME_ALT,
            [3.0, 0, 0],
            [0, 0, 0],
            [1, 0, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
            0,
        )

    fix(own, 0.0)  # carries the autopilot's own sysid: dropped, so FOLLOW has nothing to follow
    wait_sim_s(srv, 0.2)
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 23).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    t0 = wait_sim_s(srv, 0.0)  # the target drives north at 3 m/s of simulated time from here
    fix(tgt, 0.0)
    t = wait_sim_s(srv, 0.1)
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 23).result == M.MAV_RESULT_ACCEPTED
    while t - t0 < 6.0:
        fix(tgt, 3.0 * (t - t0))
        t = wait_sim_s(srv, 0.1)
    c.drain()
    pos = c.recv("LOCAL_POSITION_NED", 1.0)
    target_n = 3.0 * (pos.time_boot_ms / 1000 - t0)
    # ArduPilot keeps the offset it had when FOLLOW started: 20 m behind (south), 25 m up
    assert abs(pos.x - (target_n - 20.0)) < 3.0, (pos.x, target_n)
    assert abs(pos.z - -25.0) < 1.0 and abs(pos.vx - 3.0) < 0.6
    hb = c.recv("HEARTBEAT", 2.0, cond=lambda m: m.get_srcComponent() == 1)
    assert hb.custom_mode == 23
