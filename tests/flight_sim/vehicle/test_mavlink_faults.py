"""Bad input over MAVLink: garbage bytes, NaN setpoints, malformed and unsupported commands."""

import itertools
import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

PORT = 14604
NAN = float("nan")
VEL_YAWRATE = 1479  # velocity + yaw rate, what MAVSDK sends


def test_garbage_bytes_are_survived(realtime_sim):
    srv, c = realtime_sim(PORT)
    rng = np.random.default_rng(6)
    for _ in range(64):
        c.conn.write(rng.integers(0, 256, 1024, dtype=np.uint8).tobytes())
    reply = c.ping(123456)
    assert reply is not None, "no PING reply after the garbage burst"
    assert reply.target_system == 245 and reply.target_component == 190
    ack = c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    ver = c.recv("AUTOPILOT_VERSION", 2.0)
    assert ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert srv.stats is not None and srv.links[0].bad_data > 0
    c.recv("HEARTBEAT", 2.0)  # still alive and streaming


def test_nan_setpoint_rejected_and_not_proof_of_life(realtime_sim):
    srv, c = realtime_sim(PORT + 1)
    assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
    for _ in range(5):
        c.mav.set_position_target_local_ned_send(
            0, 1, 1, 8, VEL_YAWRATE, 0, 0, 0, NAN, 0.0, 0.0, 0, 0, 0, 0, 0
        )
    txt = c.recv("STATUSTEXT", 2.0, cond=lambda m: "setpoint rejected" in m.text)
    assert "vx" in txt.text
    # the link handles messages in order: once a PING sent after them is answered, all five are in
    assert c.ping(1) is not None
    assert srv.mav.rejected_setpoints == 5
    assert srv.vehicle.autopilot.setpoints_received == 0
    # PX4 wants a (valid) setpoint stream before OFFBOARD: NaN ones do not count
    ack = c.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    c.mav.set_position_target_local_ned_send(0, 1, 1, 8, VEL_YAWRATE, 0, 0, 0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0)
    assert c.ping(2) is not None  # handled before the mode change that follows it
    assert c.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == mavlink.MAV_RESULT_ACCEPTED
    hb = c.recv("HEARTBEAT", 2.0, cond=lambda m: m.get_srcComponent() == 1 and m.custom_mode == 6 << 16)
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    # an infinite position and an unsupported frame are rejected too
    c.mav.set_position_target_local_ned_send(0, 1, 1, 1, 3576, math.inf, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
    c.recv("STATUSTEXT", 2.0, cond=lambda m: "setpoint rejected" in m.text and "x is inf" in m.text)
    assert srv.mav.rejected_setpoints == 6


def test_bad_commands_get_failing_acks(realtime_sim):
    _, c = realtime_sim(PORT + 2)
    M = mavlink
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 7).result == M.MAV_RESULT_DENIED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, NAN).result == M.MAV_RESULT_DENIED  # not armed
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 42, 0).result == M.MAV_RESULT_DENIED  # no such PX4 mode
    assert c.command(M.MAV_CMD_DO_SET_MODE, 0, 6, 0).result == M.MAV_RESULT_DENIED  # no custom-mode flag
    assert c.command(31337).result == M.MAV_RESULT_UNSUPPORTED
    assert c.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, NAN).result == M.MAV_RESULT_DENIED
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 99999).result == M.MAV_RESULT_UNSUPPORTED
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, NAN).result == M.MAV_RESULT_DENIED
    assert (
        c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -7).result == M.MAV_RESULT_DENIED
    )
    # a COMMAND_INT the same way
    c.mav.command_int_send(1, 1, 0, 31337, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    assert c.recv("COMMAND_ACK", 2.0, cond=lambda m: m.command == 31337).result == M.MAV_RESULT_UNSUPPORTED
    # a good one still works afterwards
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED


def test_message_interval_params_home(realtime_sim):
    srv, c = realtime_sim(PORT + 3)
    M = mavlink
    ack = c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    c.recv("ATTITUDE", 1.0)
    # ten intervals on the simulator's clock: 100 ms each, exactly (30 steps of the 300 Hz grid)
    stamps = [c.recv("ATTITUDE", 1.0).time_boot_ms for _ in range(11)]
    assert [b - a for a, b in itertools.pairwise(stamps)] == [100] * 10, stamps
    ack = c.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert c.recv("MESSAGE_INTERVAL", 1.0).interval_us == 100_000
    assert (
        c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == M.MAV_RESULT_ACCEPTED
    )
    home = c.recv("HOME_POSITION", 1.0)
    assert home.latitude == round(47.397742 * 1e7)
    c.mav.param_set_send(1, 1, b"MPC_XY_VEL_MAX", 4.0, M.MAV_PARAM_TYPE_REAL32)
    pv = c.recv("PARAM_VALUE", 2.0, cond=lambda m: m.param_id == "MPC_XY_VEL_MAX")
    assert abs(pv.param_value - 4.0) < 1e-6
    assert srv.vehicle.autopilot.limits.max_speed_xy_m_s == 4.0
    c.mav.param_set_send(1, 1, b"MPC_XY_VEL_MAX", 400.0, M.MAV_PARAM_TYPE_REAL32)  # out of range
    pv = c.recv("PARAM_VALUE", 2.0, cond=lambda m: m.param_id == "MPC_XY_VEL_MAX")
    assert abs(pv.param_value - 4.0) < 1e-6
    c.mav.param_request_list_send(1, 1)
    first = c.recv("PARAM_VALUE", 2.0)
    ids = {first.param_id} | {c.recv("PARAM_VALUE", 2.0).param_id for _ in range(first.param_count - 1)}
    assert len(ids) == first.param_count and {"MIS_TAKEOFF_ALT", "SYS_HITL"} <= ids
    # a GCS downloads the (empty) plan at connect; uploads are refused with a reason
    c.mav.mission_request_list_send(1, 1, 0)
    assert c.recv("MISSION_COUNT", 2.0).count == 0
    c.mav.mission_count_send(1, 1, 3, 0)
    assert c.recv("MISSION_ACK", 2.0).type == M.MAV_MISSION_UNSUPPORTED


def test_ardupilot_profile_guided_takeoff(realtime_sim):
    _, c = realtime_sim(PORT + 4, "ardupilot")
    M = mavlink
    hb = c.recv("HEARTBEAT", 2.0, cond=lambda m: m.get_srcComponent() == 1)
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    # ArduPilot takes off only in GUIDED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0).result == M.MAV_RESULT_DENIED
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED
    c.recv("HEARTBEAT", 2.0, cond=lambda m: m.get_srcComponent() == 1 and m.custom_mode == 4)
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0).result == M.MAV_RESULT_ACCEPTED
    pos = c.recv("LOCAL_POSITION_NED", 8.0, cond=lambda m: m.z < -2.7)
    assert pos.z > -3.5
    ext = c.recv("EXTENDED_SYS_STATE", 2.0)
    assert ext.landed_state in (M.MAV_LANDED_STATE_IN_AIR, M.MAV_LANDED_STATE_TAKEOFF)
