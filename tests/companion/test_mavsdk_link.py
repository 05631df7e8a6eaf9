"""The MAVSDK backend behind the same link contract, against a pymavlink fake autopilot on loopback."""

from __future__ import annotations

import time

import pytest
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


def test_mavsdk_follow_target_own_sysid_rate_and_amsl_altitude():
    """FOLLOW_TARGET from the companion over the MAVSDK backend (MavlinkDirect), as the
    pymavlink link sends it: its own system id, >= 10 Hz, altitude AMSL."""
    import math

    import pytest

    from companion.config import CompanionConfig
    from tests.companion.doubles import settle
    from tests.companion.harness import make_rig, wait_for

    cfg = CompanionConfig()
    cfg.vehicle.follow_target.enabled = True
    with make_rig(47221, 47222, config=cfg, follow_system_id=2, backend="mavsdk") as rig:
        link = rig.companion.vehicle
        st = link.state
        # MAVSDK discovers the autopilot and its telemetry subscriptions fill the state
        assert wait_for(
            rig, lambda: math.isfinite(st.alt_amsl_m) and math.isfinite(st.down_m), max_steps=2000
        )
        now = rig.clock.now_s()
        assert rig.companion.request_track(rig.camera_src.true_box(now), now)
        t0 = rig.clock.now_s()
        rig.step(n=200)
        for _ in range(500):  # MAVSDK sends on its own thread: wait until all of them arrived
            if len(rig.autopilot.of_type("FOLLOW_TARGET")) >= link.n_follow_target:
                break
            settle()
            rig.autopilot.pump(rig.clock.now_s())
        ft = rig.autopilot.of_type("FOLLOW_TARGET")
        # the rate on the companion's clock: the message's own timestamp (ms), not when it arrived
        in_1s = [msg for _, msg in ft if t0 + 1.0 <= msg.timestamp / 1000 < t0 + 2.0]
        assert len(in_1s) >= 10, f"{len(in_1s)} FOLLOW_TARGET in 1 s"
        msg = ft[-1][1]
        assert msg.get_srcSystem() == 2 and msg.get_srcComponent() == 191 and msg.est_capabilities & 1
        assert msg.alt == pytest.approx(400.0, abs=0.01)  # the ground under a vehicle 20 m above 400 m AMSL
        lat, lon = msg.lat / 1e7, msg.lon / 1e7
        d = math.hypot((lat - 47.0) * 111_320, (lon - 8.0) * 111_320 * math.cos(math.radians(47)))
        assert 1.0 < d < 200.0
        assert rig.companion.stats.follow_target_sent == link.n_follow_target >= len(ft)
        # every message of the MAVSDK link carries the one identity MAVSDK stamps on it
        sps = rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED")
        assert sps and all(s.get_srcSystem() == 2 for _, s in sps)


def test_mavsdk_follow_target_refuses_bad_fixes_and_a_link_without_it():
    import math

    import pytest

    from companion.vehicle.base import FollowTargetFix, LinkError

    plain = MavsdkVehicleLink("udpin:127.0.0.1:47223", MonotonicClock())
    assert (plain.system_id, plain.component_id) == (1, 195)  # MAVSDK's companion-computer ids
    try:
        with pytest.raises(LinkError, match="FOLLOW_TARGET is off"):
            plain.send_follow_target(FollowTargetFix(47.0, 8.0, 400.0), 0.0)
    finally:
        plain.close()
    link = MavsdkVehicleLink("udpin:127.0.0.1:47224", MonotonicClock(), follow_system_id=2)
    try:
        assert link.system_id == 2
        with pytest.raises(LinkError, match="non-finite"):
            link.send_follow_target(FollowTargetFix(47.0, math.nan, 400.0), 0.0)
        with pytest.raises(LinkError, match="not a latitude"):
            link.send_follow_target(FollowTargetFix(97.0, 8.0, 400.0), 0.0)
        with pytest.raises(LinkError, match="no autopilot discovered"):
            link.send_follow_target(FollowTargetFix(47.0, 8.0, 400.0), 0.0)
        assert link.n_sent == 0
    finally:
        link.close()


def test_mavsdk_follow_target_drives_flight_sim_ardupilot_follow_mode():
    """Against the real simulator (ArduPilot profile, which drops FOLLOW_TARGET carrying its own
    sysid): FOLLOW is refused until the MAVSDK link's FOLLOW_TARGETs arrive, then accepted, and
    the vehicle follows a fix moving north at 3 m/s."""
    import math
    import threading

    from companion.vehicle.base import FollowTargetFix
    from flight_sim.serve import ServeConfig, SimServer
    from pvtpp.geo import geodetic_from_ne

    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v0",  # starts airborne
            mavlink=("udpout:127.0.0.1:47231", "udpout:127.0.0.1:47232"),
            camera=False,
            autopilot="ardupilot",
            zenoh_listen=("tcp/127.0.0.1:47233",),
            duration_s=60,
        )
    )
    gcs = mavutil.mavlink_connection("udpin:127.0.0.1:47232", source_system=245, source_component=190)
    clock = MonotonicClock()
    link = MavsdkVehicleLink("udpin:127.0.0.1:47231", clock, component_id=191, follow_system_id=2)
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()

    def sim_s() -> float:
        return srv.tb.t_ns(srv.vehicle.step_index) / 1e9

    def wait_sim_until(t_s: float) -> None:
        """Poll the link until the simulation reaches ``t_s`` (the deadline only guards a stall)."""
        stall = time.monotonic() + 60.0
        while sim_s() < t_s:
            assert time.monotonic() < stall, f"the simulation stalled at {sim_s():.2f} s"
            link.poll(clock.now_s())
            time.sleep(0.005)

    def set_follow_mode():
        gcs.mav.command_long_send(1, 1, m.MAV_CMD_DO_SET_MODE, 0, 1, 23, 0, 0, 0, 0, 0)
        ack = gcs.recv_match(
            type="COMMAND_ACK",
            blocking=True,
            timeout=3,
            condition=f"COMMAND_ACK.command=={m.MAV_CMD_DO_SET_MODE}",
        )
        assert ack is not None, "no ACK for DO_SET_MODE(FOLLOW)"
        return ack.result

    try:
        st = link.state
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not all(
            math.isfinite(v) for v in (st.home_lat_deg, st.alt_amsl_m, st.north_m)
        ):
            link.poll(clock.now_s())
            time.sleep(0.05)
        assert math.isfinite(st.home_lat_deg), "no home / telemetry through MAVSDK"
        assert st.autopilot == "ardupilot"
        assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)  # the GCS link knows its peer
        assert set_follow_mode() == m.MAV_RESULT_TEMPORARILY_REJECTED  # no FOLLOW_TARGET yet
        ground_amsl = st.alt_amsl_m - st.alt_rel_m
        n0 = st.north_m
        # the fix moves on the simulator's own clock, one fix every 0.1 s of simulated time for 6 s:
        # a loaded machine slows the simulation and this loop together, never one against the other
        t0 = sim_s()
        accepted = None
        for k in range(60):
            wait_sim_until(t0 + 0.1 * k)
            t = sim_s() - t0
            north = 3.0 * t
            lat, _ = geodetic_from_ne(st.home_lat_deg, st.home_lon_deg, north, 0.0)
            link.send_follow_target(
                FollowTargetFix(lat, st.home_lon_deg, ground_amsl, 3.0, 0.0, 0.0), clock.now_s()
            )
            link.poll(clock.now_s())
            if accepted is None and t > 0.3:
                accepted = set_follow_mode()
        wait_sim_until(t0 + 6.0)
        assert accepted == m.MAV_RESULT_ACCEPTED
        assert link.n_follow_target == 60
        link.poll(clock.now_s())
        assert st.north_m - n0 > 8.0, (n0, st.north_m)  # ~3 m/s behind the moving fix
        assert abs(st.vn_m_s - 3.0) < 1.0
    finally:
        srv.stop()
        th.join(timeout=5)
        srv.close()
        link.close()
        gcs.close()


def test_close_waits_for_async_results_before_destroying(caplog):
    """MAVSDK 4.1 calls a pending command's result callback into a destroyed plugin (a segfault in
    OffboardImpl::receive_command_result): close() first waits for every async call it made."""
    import threading

    link = MavsdkVehicleLink("udpin:127.0.0.1:14763", MonotonicClock())
    callbacks = []
    link._call_async("test command", lambda cb: callbacks.append(cb))
    link._call_async("test command", lambda cb: callbacks.append(cb))
    assert link._pending == 2
    order = []

    def answer():
        order.append("answered")  # before the callbacks: close() may return right after the last one
        for cb in callbacks:
            cb("SUCCESS")

    timer = threading.Timer(0.3, answer)
    timer.start()
    link.close(pending_timeout_s=30.0)
    order.append("closed")
    # it destroyed MAVSDK only after both answers, and because they came: the timeout path (which
    # says so, below) was not taken
    assert order == ["answered", "closed"] and link._pending == 0
    assert "still unanswered" not in caplog.text
    # a call that raises leaves nothing pending; one never answered is given up on, with a warning
    link = MavsdkVehicleLink("udpin:127.0.0.1:14764", MonotonicClock())

    def boom(cb):
        raise RuntimeError("no system")

    with pytest.raises(RuntimeError, match="no system"):
        link._call_async("test command", boom)
    assert link._pending == 0
    link._call_async("test command", lambda cb: None)
    link.close(pending_timeout_s=0.2)
    assert "1 async command(s) still unanswered" in caplog.text


def test_mavsdk_link_buffers_attitude_for_headerless_frames():
    """ATTITUDE (with its time_boot_ms), the gimbal device's attitude and the position reach the
    headerless-frame buffer, on the caller's thread, as the pymavlink link's do."""
    import math

    from companion.attitude import TelemetryAttitude
    from companion.wire import CameraIntrinsics

    port = 14767
    ap = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    gimbal = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=154)
    q_down = [math.cos(-0.2), 0.0, math.sin(-0.2), 0.0]  # pitched 0.4 rad down against the horizon
    clock = MonotonicClock()
    link = MavsdkVehicleLink(f"udpin:127.0.0.1:{port}", clock)
    link.attitude = TelemetryAttitude("synced")
    t0 = time.monotonic()
    try:
        deadline = t0 + 15
        while time.monotonic() < deadline and (
            min(len(link.attitude.vehicle), len(link.attitude.position), len(link.attitude.gimbal)) < 5
        ):
            boot_ms = int((time.monotonic() - t0) * 1000) + 5000
            ap.mav.heartbeat_send(
                m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, 4
            )
            ap.mav.attitude_send(boot_ms, 0.1, -0.05, 0.5, 0.0, 0.0, 0.2)
            ap.mav.local_position_ned_send(boot_ms, 1.0, 2.0, -15.0, 0.5, 0.0, 0.0)
            gimbal.mav.heartbeat_send(m.MAV_TYPE_GIMBAL, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE)
            gimbal.mav.gimbal_device_attitude_status_send(0, 0, boot_ms, 0, q_down, 0.0, 0.0, 0.0, 0)
            ap.mav.gimbal_manager_status_send(boot_ms, 0, 154, 0, 0, 0, 0)
            for msg in [*drain(ap), *drain(gimbal)]:
                if msg.get_type() == "COMMAND_LONG":
                    if (
                        msg.command == m.MAV_CMD_REQUEST_MESSAGE
                        and int(msg.param1) == m.MAVLINK_MSG_ID_GIMBAL_MANAGER_INFORMATION
                    ):  # MAVSDK finds the gimbal through its manager
                        ap.mav.gimbal_manager_information_send(
                            boot_ms, 0, 154, -3.1, 3.1, -1.5, 0.5, -3.1, 3.1
                        )
                    ap.mav.command_ack_send(msg.command, m.MAV_RESULT_ACCEPTED)
            link.poll(clock.now_s())
            time.sleep(0.05)
        assert min(len(link.attitude.vehicle), len(link.attitude.position), len(link.attitude.gimbal)) >= 5
        header = link.attitude.header_for(7, clock.now_s(), CameraIntrinsics.from_hfov(640, 480, 60.0))
        assert header is not None
        roll, pitch, yaw = (
            math.radians(v)
            for v in (header.vehicle_roll_deg, header.vehicle_pitch_deg, header.vehicle_yaw_deg)
        )
        assert (roll, pitch) == (pytest.approx(0.1, abs=0.02), pytest.approx(-0.05, abs=0.02))
        assert yaw == pytest.approx(0.5, abs=0.05)  # the yaw rate extrapolates it a little
        # the gimbal's 0.4 rad down against the horizon is about 0.35 rad down from the body
        assert math.radians(header.gimbal_pitch_deg) == pytest.approx(-0.35, abs=0.05)
        # stamped from time_boot_ms: never later than arrival, and the samples are 50 ms apart
        assert link.attitude.vehicle.newest_t_s <= clock.now_s()
    finally:
        link.close()
        ap.close()
        gimbal.close()
