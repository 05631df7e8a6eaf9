"""A pymavlink client drives the gimbal (Gimbal Protocol v2) with angle and rate setpoints."""

import math

from pymavlink.dialects.v20 import common as mavlink

from flight_sim.gimbal import quaternion_to_euler

from .conftest import wait_sim_s

PORT = 14602
NAN = float("nan")


def _gimbal_deg(client):
    m = client.recv("GIMBAL_DEVICE_ATTITUDE_STATUS", 2.0)
    assert m.get_srcComponent() == 154
    _, pitch, yaw = quaternion_to_euler(tuple(m.q))
    return math.degrees(pitch), math.degrees(yaw)


def _settle(srv, client, s=0.8):
    wait_sim_s(srv, s)
    client.conn.recv_msg()
    while client.conn.recv_msg() is not None:
        pass


def test_gimbal_angle_and_rate_setpoints(realtime_sim):
    srv, c = realtime_sim(PORT, "px4")
    pitch0, yaw0 = _gimbal_deg(c)
    assert abs(pitch0 - -30.0) < 0.5 and abs(yaw0) < 0.5

    # PX4: setpoints from someone without primary control are ignored
    c.mav.gimbal_manager_set_pitchyaw_send(1, 1, 0, 0, math.radians(-60), math.radians(40), NAN, NAN)
    c.recv("STATUSTEXT", 2.0, cond=lambda m: "not in control" in m.text)
    _settle(srv, c, 0.5)
    assert abs(_gimbal_deg(c)[0] - -30.0) < 0.5

    ack = c.command(mavlink.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, -2, -2, -1, -1, 0, 0, 0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    st = c.recv("GIMBAL_MANAGER_STATUS", 3.0, cond=lambda m: m.primary_control_sysid == 245)
    assert st.primary_control_compid == 190

    # angles (rad, NaN rates)
    c.mav.gimbal_manager_set_pitchyaw_send(1, 1, 0, 0, math.radians(-45), math.radians(30), NAN, NAN)
    _settle(srv, c, 1.0)
    pitch, yaw = _gimbal_deg(c)
    assert abs(pitch - -45.0) < 1.0 and abs(yaw - 30.0) < 1.0

    # rates only (NaN angles): -10 deg/s pitch, +20 deg/s yaw for ~1.5 s of simulated time
    t0 = t = wait_sim_s(srv, 0.0)
    while t - t0 < 1.5:
        c.mav.gimbal_manager_set_pitchyaw_send(1, 1, 0, 0, NAN, NAN, math.radians(-10), math.radians(20))
        t = wait_sim_s(srv, 0.1)
    c.mav.gimbal_manager_set_pitchyaw_send(1, 1, 0, 0, NAN, NAN, 0.0, 0.0)
    _settle(srv, c, 0.4)
    pitch2, yaw2 = _gimbal_deg(c)
    assert -62.0 < pitch2 < -57.0, pitch2
    assert 56.0 < yaw2 < 64.0, yaw2
    _settle(srv, c, 0.5)  # zero rate holds the angle
    pitch3, yaw3 = _gimbal_deg(c)
    assert abs(pitch3 - pitch2) < 0.5 and abs(yaw3 - yaw2) < 0.5

    # beyond the mechanical limit: clamped to -90
    c.mav.gimbal_manager_set_pitchyaw_send(1, 1, 0, 0, math.radians(-120), NAN, NAN, NAN)
    _settle(srv, c, 1.2)
    assert abs(_gimbal_deg(c)[0] - -90.0) < 0.5

    # the low-rate command, in degrees, acknowledged
    ack = c.command(mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 10.0, -20.0, NAN, NAN, 0, 0, 0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    _settle(srv, c, 1.2)
    pitch, yaw = _gimbal_deg(c)
    assert abs(pitch - 10.0) < 1.0 and abs(yaw - -20.0) < 1.0
    bad = c.command(mavlink.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, 500.0, 0.0, NAN, NAN, 0, 0, 0)
    assert bad.result == mavlink.MAV_RESULT_DENIED
    bad = c.command(mavlink.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, 999, 0, -1, -1, 0, 0, 0)
    assert bad.result == mavlink.MAV_RESULT_DENIED


def test_gimbal_ardupilot_needs_no_control_and_reports_info(realtime_sim):
    srv, c = realtime_sim(PORT + 1, "ardupilot")
    c.mav.gimbal_manager_set_pitchyaw_send(1, 1, 0, 0, math.radians(-70), NAN, NAN, NAN)
    _settle(srv, c, 1.0)
    assert abs(_gimbal_deg(c)[0] - -70.0) < 1.0
    ack = c.command(
        mavlink.MAV_CMD_REQUEST_MESSAGE,
        mavlink.MAVLINK_MSG_ID_GIMBAL_DEVICE_INFORMATION,
        target_component=154,
    )
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.get_srcComponent() == 154
    info = c.recv("GIMBAL_DEVICE_INFORMATION", 2.0)
    assert abs(math.degrees(info.pitch_min) - -90.0) < 1e-3
    hb = c.recv("HEARTBEAT", 3.0, cond=lambda m: m.get_srcComponent() == 154)
    assert hb.type == mavlink.MAV_TYPE_GIMBAL
