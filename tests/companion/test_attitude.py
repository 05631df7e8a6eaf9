"""The camera attitude from telemetry (companion.attitude): slerp, the buffers, the built header,
the pymavlink link's feed, and a headerless frame getting its attitude (companion.pose)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.attitude import (
    AttitudeSample,
    AttitudeSeries,
    PositionSample,
    PositionSeries,
    TelemetryAttitude,
    euler_rates_from_body,
    euler_to_quat,
    gimbal_yaw_in_earth_frame,
    quat_to_euler,
    slerp,
)
from companion.egomotion import CameraPose
from companion.pose import with_attitude
from companion.sources.base import Frame
from companion.wire import CameraIntrinsics, FrameEncoding, FrameHeader

D = math.radians
NAN3 = (math.nan, math.nan, math.nan)


def yaw_deg(q) -> float:
    return math.degrees(quat_to_euler(q)[2])


def test_slerp_of_yaw_is_the_angle_between_by_hand():
    q10, q30 = euler_to_quat(0, 0, D(10)), euler_to_quat(0, 0, D(30))
    assert yaw_deg(slerp(q10, q30, 0.5)) == pytest.approx(20.0, abs=1e-9)
    assert yaw_deg(slerp(q10, q30, 0.25)) == pytest.approx(15.0, abs=1e-9)
    # through north: 350 -> 10 deg, a quarter of the way is 355 deg (-5), never through 180
    q350, q10b = euler_to_quat(0, 0, D(350)), euler_to_quat(0, 0, D(10))
    assert yaw_deg(slerp(q350, q10b, 0.25)) == pytest.approx(-5.0, abs=1e-9)
    assert yaw_deg(slerp(q350, q10b, 0.75)) == pytest.approx(5.0, abs=1e-9)
    # the sign of a quaternion does not matter (q and -q: the short way all the same)
    neg = tuple(-v for v in q10b)
    assert yaw_deg(slerp(q350, neg, 0.5)) == pytest.approx(0.0, abs=1e-9)
    # pitch about a fixed yaw: -20 -> -40 deg at 0.5 is -30
    a, b = euler_to_quat(0, D(-20), D(90)), euler_to_quat(0, D(-40), D(90))
    r, p, y = (math.degrees(v) for v in quat_to_euler(slerp(a, b, 0.5)))
    assert (r, p, y) == pytest.approx((0.0, -30.0, 90.0), abs=1e-9)


def test_euler_rates_from_body_rates_by_hand():
    assert euler_rates_from_body(0, 0, 0.1, 0.2, 0.3) == pytest.approx((0.1, 0.2, 0.3))
    # rolled 90 deg: the body's pitch axis points down, so a body pitch rate is a yaw rate
    assert euler_rates_from_body(D(90), 0, 0, 1.0, 0) == pytest.approx((0.0, 0.0, 1.0), abs=1e-12)
    # pitched 45 deg, body yaw rate r: roll rate r tan 45 = r, yaw rate r / cos 45
    assert euler_rates_from_body(0, D(45), 0, 0, 1.0) == pytest.approx((1.0, 0.0, math.sqrt(2)))


def test_a_series_interpolates_extrapolates_with_rates_holds_then_gives_up():
    s = AttitudeSeries(max_extrapolation_s=0.1, max_age_s=0.5)
    assert s.at(0.0) is None
    s.add(AttitudeSample(1.0, euler_to_quat(0, 0, D(10)), (0.0, 0.0, D(100))))
    s.add(AttitudeSample(1.04, euler_to_quat(0, 0, D(14)), (0.0, 0.0, D(100))))
    q, _, how = s.at(1.01)
    assert (yaw_deg(q), how) == (pytest.approx(11.0, abs=1e-9), "interpolated")
    q, _, how = s.at(1.04)
    assert (yaw_deg(q), how) == (pytest.approx(14.0, abs=1e-9), "interpolated")
    q, _, how = s.at(1.09)  # 50 ms past the newest at 100 deg/s: +5 deg
    assert (yaw_deg(q), how) == (pytest.approx(19.0, abs=1e-9), "extrapolated")
    q, _, how = s.at(1.3)  # past the extrapolation limit: the newest held
    assert (yaw_deg(q), how) == (pytest.approx(14.0, abs=1e-9), "held")
    assert s.at(1.6) is None  # older than max_age_s
    # a sample from before the newest: the sender restarted, its stream starts again
    s.add(AttitudeSample(0.2, euler_to_quat(0, 0, D(50))))
    assert len(s) == 1
    q, _, how = s.at(0.25)  # no rates known: held, not extrapolated
    assert (yaw_deg(q), how) == (pytest.approx(50.0, abs=1e-9), "held")


def test_a_position_series_interpolates_and_extrapolates_with_velocity():
    s = PositionSeries()
    s.add(PositionSample(0.0, (0.0, 0.0, -10.0), (4.0, 0.0, 0.0)))
    s.add(PositionSample(0.04, (0.16, 0.0, -10.0), (4.0, 0.0, 0.0)))
    assert s.at(0.01) == (pytest.approx((0.04, 0.0, -10.0)), "interpolated")
    assert s.at(0.09) == (pytest.approx((0.36, 0.0, -10.0)), "extrapolated")


def _telemetry(gimbal_earth: bool = False) -> TelemetryAttitude:
    t = TelemetryAttitude("sender")
    for ts, yaw in ((1.0, 90.0), (1.04, 94.0)):
        t.add_vehicle(ts, ts, (D(2), D(5), D(yaw)), (0.0, 0.0, 0.0))
        t.add_position(ts, ts, (10.0 + ts, 0.0, -20.0), NAN3)
    # the gimbal: pitch -30 deg against the horizon, yaw +10 deg from the nose (or 100 deg from north)
    for ts in (0.99, 1.03, 1.07):
        gy = 100.0 if gimbal_earth else 10.0
        t.add_gimbal(ts, ts, euler_to_quat(0.0, D(-30), D(gy)), NAN3, gimbal_earth)
    return t


INTR = CameraIntrinsics(640, 480, 320.0, 320.0, 320.0, 240.0)


@pytest.mark.parametrize("earth", [False, True])
def test_the_built_header_has_the_simulators_conventions(earth):
    h = _telemetry(earth).header_for(7, 1.02, INTR)
    assert h is not None and h.frame_index == 7 and h.t_capture_ns == 1_020_000_000
    assert (h.vehicle_roll_deg, h.vehicle_pitch_deg, h.vehicle_yaw_deg) == pytest.approx((2.0, 5.0, 92.0))
    # body-relative gimbal angles: the device's horizon-relative roll / pitch less the body's
    yaw_rel = 8.0 if earth else 10.0  # 100 deg from north with the nose at 92
    assert (h.gimbal_roll_deg, h.gimbal_pitch_deg, h.gimbal_yaw_deg) == pytest.approx((-2.0, -35.0, yaw_rel))
    assert (h.vehicle_north_m, h.vehicle_east_m, h.vehicle_down_m) == pytest.approx((11.02, 0.0, -20.0))
    pose = CameraPose.from_header(h)
    assert (
        math.degrees(pose.yaw_rad),
        math.degrees(pose.pitch_rad),
        math.degrees(pose.roll_rad),
    ) == pytest.approx((100.0 if earth else 102.0, -30.0, 0.0))
    assert (h.fx_px, h.cx_px, h.width_px) == (320.0, 320.0, 640)


def test_no_gimbal_status_is_a_camera_fixed_to_the_body_and_no_attitude_is_no_header():
    t = TelemetryAttitude("sender")
    assert t.header_for(0, 1.0, INTR) is None
    t.add_vehicle(1.0, 1.0, (0.0, D(-3), D(45)), (0.0, 0.0, 0.0))
    h = t.header_for(1, 1.0, INTR)
    assert (h.gimbal_pitch_deg, h.gimbal_yaw_deg, h.vehicle_pitch_deg) == pytest.approx((0.0, 0.0, -3.0))
    assert math.isnan(h.vehicle_north_m)  # no position yet
    assert t.counts == {"missing": 1, "interpolated": 1}


def test_synced_telemetry_stamps_map_the_senders_clock_onto_ours():
    t = TelemetryAttitude("synced")
    # the autopilot booted 100 s before our clock's zero; arrivals 5 ms then 2 ms after sending
    t.add_vehicle(100.0, 0.005, (0.0, 0.0, D(10)), (0.0, 0.0, 0.0))
    t.add_vehicle(100.04, 0.042, (0.0, 0.0, D(14)), (0.0, 0.0, 0.0))
    # each sample is mapped with the smallest offset seen so far: 100 - 99.995 = 0.005, then
    # 100.04 - 99.998 = 0.042 (never later than its arrival); halfway between them is 12 deg
    q, _, how = t.vehicle.at(0.0235)
    assert (yaw_deg(q), how) == (pytest.approx(12.0, abs=1e-6), "interpolated")


def test_gimbal_yaw_frame_follows_the_messages_rule():
    kw = {"in_vehicle": 32, "in_earth": 64, "yaw_lock": 16}
    assert gimbal_yaw_in_earth_frame(32 | 16, **kw) is False
    assert gimbal_yaw_in_earth_frame(64, **kw) is True
    assert gimbal_yaw_in_earth_frame(16, **kw) is True  # neither frame flag: YAW_LOCK means earth
    assert gimbal_yaw_in_earth_frame(0, **kw) is False


def _frame(header: FrameHeader | None) -> Frame:
    return Frame(3, 1.02, np.zeros((480, 640, 3), np.uint8), header)


def test_with_attitude_per_mode():
    tel = _telemetry()
    plain = _frame(None)
    f, src = with_attitude(plain, "auto", tel, 90.0)
    assert src == "telemetry" and f.header is not None and f.header.vehicle_yaw_deg == pytest.approx(92.0)
    assert f.header.fx_px == pytest.approx(320.0)  # 90 deg over 640 px
    assert with_attitude(plain, "header", tel, 90.0) == (plain, "none")
    assert with_attitude(plain, "auto", TelemetryAttitude(), 90.0) == (plain, "none")
    assert with_attitude(plain, "telemetry", None, 90.0) == (plain, "none")  # nothing buffered
    sim = tel.header_for(3, 1.02, CameraIntrinsics(640, 480, 400.0, 400.0, 321.0, 241.0))
    sim = FrameHeader(
        **{**sim.__dict__, "vehicle_yaw_deg": 0.0, "encoding": FrameEncoding.JPEG, "payload_len": 9}
    )
    with_header = _frame(sim)
    assert with_attitude(with_header, "auto", tel, 90.0) == (with_header, "header")
    f, src = with_attitude(with_header, "telemetry", tel, 90.0)
    assert src == "telemetry" and f.header.vehicle_yaw_deg == pytest.approx(92.0)
    assert (f.header.fx_px, f.header.encoding, f.header.payload_len) == (400.0, FrameEncoding.JPEG, 9)


def test_the_pymavlink_link_buffers_attitude_gimbal_and_position_with_their_stamps():
    from pymavlink.dialects.v20 import ardupilotmega as m

    from companion.vehicle.mavlink import MavlinkVehicleLink

    link = MavlinkVehicleLink("udpin:127.0.0.1:0")
    try:
        link.autopilot_system_id = 1
        link.attitude = TelemetryAttitude("sender")
        parser = m.MAVLink(None)
        parser.robust_parsing = True

        def deliver(msg, compid: int, now_s: float) -> None:
            buf = msg.pack(m.MAVLink(None, srcSystem=1, srcComponent=compid))
            for got in parser.parse_buffer(buf) or []:
                link._handle(got, now_s)

        for ms, yaw in ((1000, 90.0), (1040, 94.0)):
            deliver(m.MAVLink_attitude_message(ms, D(1), D(4), D(yaw), 0.0, 0.0, 0.0), 1, 5.0)
            deliver(m.MAVLink_local_position_ned_message(ms, ms / 100.0, 0.0, -20.0, 0, 0, 0), 1, 5.0)
        flags = m.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
        for ms in (990, 1030, 1070):
            q = euler_to_quat(0.0, D(-30), D(10))
            deliver(
                m.MAVLink_gimbal_device_attitude_status_message(0, 0, ms, flags, q, *NAN3, 0, 0.0, 0.0),
                154,
                5.0,
            )
        h = link.attitude.header_for(0, 1.02, INTR)
        assert h.vehicle_yaw_deg == pytest.approx(92.0) and h.vehicle_north_m == pytest.approx(10.2)
        assert (h.gimbal_pitch_deg, h.gimbal_yaw_deg) == pytest.approx((-34.0, 10.0))
    finally:
        link.close()


@pytest.mark.parametrize(
    ("mode", "lockstep", "stamp"),
    [
        ("header", False, None),
        ("auto", False, "synced"),
        ("telemetry", False, "synced"),
        ("auto", True, "sender"),
    ],
)
def test_telemetry_is_buffered_only_where_the_camera_attitude_can_read_it(mode, lockstep, stamp):
    import dataclasses

    from companion.config import CameraConfig, CompanionConfig
    from companion.factory import telemetry_attitude

    cfg = CompanionConfig(camera=CameraConfig(attitude=mode))
    if lockstep:  # the stamp rule alone (no lockstep flight is built from this config)
        cfg = dataclasses.replace(cfg, lockstep=dataclasses.replace(cfg.lockstep, enabled=True))
    tel = telemetry_attitude(cfg)
    assert (None if tel is None else tel.stamp) == stamp


def test_a_link_without_a_telemetry_buffer_still_reads_its_state():
    from pymavlink.dialects.v20 import ardupilotmega as m

    from companion.vehicle.mavlink import MavlinkVehicleLink

    link = MavlinkVehicleLink("udpin:127.0.0.1:0")
    try:
        assert link.attitude is None  # nothing is buffered unless the factory asks for it
        link.autopilot_system_id = 1
        parser = m.MAVLink(None)
        parser.robust_parsing = True
        flags = m.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
        q = euler_to_quat(0.0, D(-30), D(10))
        for msg, compid in (
            (m.MAVLink_attitude_message(1000, D(1), D(4), D(90.0), 0.0, 0.0, 0.0), 1),
            (m.MAVLink_local_position_ned_message(1000, 10.0, 0.0, -20.0, 0, 0, 0), 1),
            (m.MAVLink_gimbal_device_attitude_status_message(0, 0, 990, flags, q, *NAN3, 0, 0.0, 0.0), 154),
        ):
            for got in parser.parse_buffer(msg.pack(m.MAVLink(None, srcSystem=1, srcComponent=compid))) or []:
                link._handle(got, 5.0)
        st = link.state
        assert st.yaw_deg == pytest.approx(90.0) and st.north_m == pytest.approx(10.0)
        assert (st.gimbal_pitch_deg, st.gimbal_yaw_deg) == pytest.approx((-30.0, 10.0))
        assert link.attitude is None
    finally:
        link.close()
