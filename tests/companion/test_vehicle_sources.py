"""Only the autopilot speaks for the vehicle (issue 15, finding 2), real pymavlink on loopback:
telemetry, home and ACKs from another system (or another component) change nothing and are
counted per source; the gimbal device's status is read from any component of the autopilot's system;
a configured autopilot system id is the only one heard."""

from __future__ import annotations

import logging
import math

import pytest
from pymavlink import mavutil

from companion.config import CompanionConfig, VehicleLinkConfig
from companion.vehicle.base import LinkError
from companion.vehicle.mavlink import MavlinkVehicleLink
from tests.companion.doubles import FakeAutopilot
from tests.companion.harness import make_rig, wait_for

m = mavutil.mavlink


def _sender(port: int, sysid: int, compid: int):
    return mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid
    )


def _spoof(conn, *, north_m: float = 5_000_000.0) -> None:
    """What a hostile system sends to speak for the vehicle: an autopilot heartbeat, a position
    and a home thousands of km away, an ACK and a gimbal attitude."""
    mav = conn.mav
    mav.heartbeat_send(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, m.MAV_MODE_FLAG_SAFETY_ARMED, 0, 4)
    lat, lon = FakeAutopilot.latlon(north_m, 0.0)
    mav.global_position_int_send(0, round(lat * 1e7), round(lon * 1e7), 400_000, 20_000, 0, 0, 0, 0)
    mav.home_position_send(
        round(lat * 1e7), round(lon * 1e7), 400_000, north_m, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0
    )
    mav.local_position_ned_send(0, north_m, 0.0, -20.0, 3.0, 0.0, 0.0)
    mav.attitude_send(0, 0.5, 0.5, 0.5, 0.0, 0.0, 0.0)
    mav.command_ack_send(m.MAV_CMD_DO_SET_MODE, m.MAV_RESULT_DENIED)


def test_spoofed_telemetry_home_and_acks_from_another_system_change_nothing(caplog):
    cfg = CompanionConfig()
    cfg.safety.limits.geofence_radius_m = 50.0
    rig = make_rig(47471, 47472, config=cfg)
    spoofer = _sender(47471, 77, 1)
    try:
        rig.step(n=5)
        veh = rig.companion.vehicle
        ap = rig.autopilot
        ap.home_position(0.0, 0.0)
        assert wait_for(rig, lambda: math.isfinite(veh.state.home_lat_deg), max_steps=50)
        now = rig.clock.now_s()
        assert rig.companion.request_track(rig.camera_src.true_box(now), now)
        assert wait_for(rig, lambda: veh.engaged, max_steps=400)  # PX4 OFFBOARD after the stream
        rig.step(n=60)
        before = veh.state.as_log()
        home = (veh.state.home_north_m, veh.state.home_east_m, veh.state.home_lat_deg, veh.state.home_lon_deg)
        lat_lon = (veh.state.lat_deg, veh.state.lon_deg)
        caplog.set_level(logging.WARNING, logger="companion.vehicle.mavlink")

        for _ in range(3):
            _spoof(spoofer)
            rig.step(n=5)
        rig.step(n=20)

        st = veh.state
        assert st.system_id == 1 and veh.autopilot_system_id == 1
        assert (st.home_north_m, st.home_east_m, st.home_lat_deg, st.home_lon_deg) == home
        assert (st.lat_deg, st.lon_deg) == pytest.approx(lat_lon, abs=1e-6)
        assert st.as_log() == before  # position, attitude, armed, custom mode: all the autopilot's
        assert not any("refused command" in r.getMessage() for r in caplog.records)
        # no geofence breach from a spoofed home or position: still following
        assert rig.companion.stats.geofence_breaches == 0 and not rig.companion.fence_hold
        assert rig.companion.supervisor.state.value == "ACTIVE"
        texts = [msg.text for _, msg in rig.gcs_of_type("STATUSTEXT")]
        assert not any("geofence" in t for t in texts), texts
        # counted per (sysid, compid, type), logged once for the source
        for mtype in (
            "HEARTBEAT",
            "GLOBAL_POSITION_INT",
            "HOME_POSITION",
            "LOCAL_POSITION_NED",
            "COMMAND_ACK",
        ):
            assert veh.foreign[(77, 1, mtype)] == 3, mtype
        warned = [r for r in caplog.records if "ignoring" in r.getMessage() and "77/1" in r.getMessage()]
        assert len(warned) == 1
        # the fake autopilot ACKs DO_SET_MODE with ACCEPTED; the spoofed DENIED was not taken
        assert veh.acks.get(m.MAV_CMD_DO_SET_MODE, m.MAV_RESULT_ACCEPTED) == m.MAV_RESULT_ACCEPTED
    finally:
        spoofer.close()
        rig.close()


def test_another_component_of_the_autopilot_system_is_heard_only_for_the_gimbal_status():
    rig = make_rig(47473, 47474)
    gimbal = _sender(47473, 1, 154)
    try:
        rig.step(n=5)
        veh = rig.companion.vehicle
        n_before = veh.state.north_m
        _spoof(gimbal)  # a gimbal device (or anything on the vehicle's bus) speaking for the autopilot
        half = math.radians(-30.0) / 2
        gimbal.mav.gimbal_device_attitude_status_send(
            1, 1, 0, 0, [math.cos(half), 0.0, math.sin(half), 0.0], math.nan, math.nan, math.nan, 0
        )
        assert wait_for(rig, lambda: veh.state.t_gimbal_s is not None, max_steps=30)
        assert veh.state.gimbal_pitch_deg == pytest.approx(-30.0, abs=1e-3)
        assert veh.state.north_m == n_before
        assert veh.foreign[(1, 154, "LOCAL_POSITION_NED")] == 1
        assert veh.foreign[(1, 154, "HOME_POSITION")] == 1
        assert (1, 154, "GIMBAL_DEVICE_ATTITUDE_STATUS") not in veh.foreign
    finally:
        gimbal.close()
        rig.close()


def test_a_configured_autopilot_system_is_the_only_one_heard():
    link = MavlinkVehicleLink("udpin:127.0.0.1:47475", system_id=1, autopilot_system_id=5)
    other, ours = _sender(47475, 1, 1), _sender(47475, 5, 1)
    try:
        _spoof(other, north_m=100.0)
        for t in range(20):
            link.poll(t * 0.01)
        assert link.state.t_last_heartbeat_s is None and math.isnan(link.state.north_m)
        assert link.foreign[(1, 1, "HEARTBEAT")] == 1 and link.foreign[(1, 1, "GLOBAL_POSITION_INT")] == 1
        _spoof(ours, north_m=7.0)
        ok = False
        for t in range(20, 60):
            link.poll(t * 0.01)
            if link.state.north_m == 7.0:
                ok = True
                break
        assert ok and link.state.system_id == 5 and link.acks == {m.MAV_CMD_DO_SET_MODE: m.MAV_RESULT_DENIED}
    finally:
        for c in (other, ours):
            c.close()
        link.close()
    with pytest.raises(LinkError, match="1..255"):
        MavlinkVehicleLink("udpin:127.0.0.1:47477", autopilot_system_id=300)


def test_telemetry_before_the_first_autopilot_heartbeat_is_not_read():
    link = MavlinkVehicleLink("udpin:127.0.0.1:47478", system_id=1)
    ap = _sender(47478, 1, 1)
    try:
        lat, lon = FakeAutopilot.latlon(10.0, 0.0)
        ap.mav.global_position_int_send(0, round(lat * 1e7), round(lon * 1e7), 400_000, 20_000, 0, 0, 0, 0)
        for t in range(20):
            link.poll(t * 0.01)
        assert link.n_before_autopilot == 1 and math.isnan(link.state.lat_deg)
        ap.mav.heartbeat_send(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 0, 0, 4)
        ap.mav.global_position_int_send(0, round(lat * 1e7), round(lon * 1e7), 400_000, 20_000, 0, 0, 0, 0)
        for t in range(20, 60):
            link.poll(t * 0.01)
            if math.isfinite(link.state.lat_deg):
                break
        assert link.autopilot_system_id == 1 and link.state.lat_deg == pytest.approx(lat, abs=1e-6)
    finally:
        ap.close()
        link.close()


def test_the_autopilot_system_id_config_key_is_checked():
    with pytest.raises(ValueError, match=r"vehicle.autopilot_system_id must be in \[0, 255\]"):
        VehicleLinkConfig(autopilot_system_id=256)


def test_a_message_whose_handling_raises_is_counted_and_the_link_goes_on(monkeypatch, caplog):
    link = MavlinkVehicleLink("udpin:127.0.0.1:47479", system_id=1)
    ap = _sender(47479, 1, 1)

    def broken(msg, now_s):
        raise KeyError("a bug in a handler")

    monkeypatch.setitem(link._handlers, "ATTITUDE", broken)
    caplog.set_level(logging.ERROR, logger="companion.vehicle.mavlink")
    try:
        _spoof(ap, north_m=9.0)  # from the autopilot itself: heartbeat, positions, attitude (broken)
        _spoof(ap, north_m=9.0)
        for t in range(60):
            link.poll(t * 0.01)
            if link.n_errors == 2 and link.acks:
                break
        assert link.n_errors == 2 and link.state.north_m == 9.0  # the messages after it were read
        assert link.acks == {m.MAV_CMD_DO_SET_MODE: m.MAV_RESULT_DENIED}
        assert len([r for r in caplog.records if "handling ATTITUDE raised" in r.getMessage()]) == 1
    finally:
        ap.close()
        link.close()
