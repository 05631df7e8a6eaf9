"""The MAVSDK backend behind the same link contract, against a pymavlink fake autopilot on loopback."""

from __future__ import annotations

import time

from pymavlink import mavutil

from companion.control import VelocitySetpoint
from companion.vehicle.mavsdk_link import MavsdkVehicleLink, mavsdk_url
from pvtpp.clock import MonotonicClock
from tests.companion.doubles import drain

m = mavutil.mavlink


def test_url_translation():
    assert mavsdk_url("udpin:0.0.0.0:14540") == "udpin://0.0.0.0:14540"
    assert mavsdk_url("udpin://0.0.0.0:14540") == "udpin://0.0.0.0:14540"
    assert mavsdk_url("serial:///dev/ttyTHS1:921600") == "serial:///dev/ttyTHS1:921600"


def test_mavsdk_link_telemetry_and_body_velocity():
    port = 14761
    ap = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    clock = MonotonicClock()
    link = MavsdkVehicleLink(f"udpin:127.0.0.1:{port}", clock)
    got = []
    try:
        deadline = time.monotonic() + 15
        sent_sp = False
        while time.monotonic() < deadline:
            ap.mav.heartbeat_send(
                m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, 4
            )
            ap.mav.local_position_ned_send(0, 1.0, 2.0, -15.0, 0.5, 0.0, 0.0)
            ap.mav.attitude_send(0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0)
            for msg in drain(ap):
                if msg.get_type() == "COMMAND_LONG":
                    if (
                        msg.command == m.MAV_CMD_REQUEST_MESSAGE
                        and int(msg.param1) == m.MAVLINK_MSG_ID_AUTOPILOT_VERSION
                    ):
                        ap.mav.autopilot_version_send(
                            0, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18
                        )
                    ap.mav.command_ack_send(msg.command, m.MAV_RESULT_ACCEPTED)
                got.append(msg)
            link.poll(clock.now_s())
            if link.state.t_last_heartbeat_s is not None and link.state.down_m == -15.0 and not sent_sp:
                link.send_velocity(VelocitySetpoint(1.5, 0.0, 0.0, 0.2), clock.now_s())
                link.engage(clock.now_s())
                sent_sp = True
            if any(x.get_type() == "SET_POSITION_TARGET_LOCAL_NED" for x in got):
                break
            time.sleep(0.05)
        assert link.state.autopilot == "px4"
        assert link.state.north_m == 1.0 and abs(link.state.yaw_deg - 28.6479) < 0.01
        sps = [x for x in got if x.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
        assert sps, "MAVSDK did not stream the body velocity"
        sp = sps[-1]
        assert sp.coordinate_frame == m.MAV_FRAME_BODY_NED and sp.type_mask == 1479
        assert abs(sp.vx - 1.5) < 1e-6 and abs(sp.yaw_rate - 0.2) < 1e-4
    finally:
        link.close()
        ap.close()
