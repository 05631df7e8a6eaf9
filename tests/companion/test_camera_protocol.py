"""Acceptance: a GCS drives tracking through the MAVLink camera component (real pymavlink on loopback)."""

from __future__ import annotations

import time

import pytest
from pymavlink import mavutil

from companion.config import CompanionConfig
from tests.companion.doubles import BlobTracker
from tests.companion.harness import gcs_command, make_rig, wait_for

m = mavutil.mavlink


@pytest.fixture
def rig():
    r = make_rig(14711, 14712)
    # the GCS learns the camera's address from its heartbeat
    assert wait_for(r, lambda: r.gcs_of_type("HEARTBEAT"), max_steps=50)
    yield r
    r.close()


def acks(rig, command):
    return [msg for _, msg in rig.gcs_of_type("COMMAND_ACK") if msg.command == command]


def test_camera_heartbeat_and_information(rig):
    hb = rig.gcs_of_type("HEARTBEAT")[0][1]
    assert hb.get_srcComponent() == 100 and hb.type == m.MAV_TYPE_CAMERA
    gcs_command(rig, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_CAMERA_INFORMATION)
    info = wait_for(rig, lambda: rig.gcs_of_type("CAMERA_INFORMATION"))
    assert info, "no CAMERA_INFORMATION in reply to REQUEST_MESSAGE(259)"
    flags = info[0][1].flags
    assert flags & m.CAMERA_CAP_FLAGS_HAS_TRACKING_RECTANGLE and flags & m.CAMERA_CAP_FLAGS_HAS_TRACKING_POINT
    assert acks(rig, m.MAV_CMD_REQUEST_MESSAGE)[0].result == m.MAV_RESULT_ACCEPTED


def test_track_rectangle_active_then_stop_idle(rig):
    gcs_command(rig, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS, 50_000)
    rig.step(n=5)
    t = rig.clock.now_s()
    box = rig.camera_src.true_box(t).to_corners()
    # a loose rectangle around the target, normalised
    x1, y1, x2, y2 = (box[0] - 4) / 320, (box[1] - 4) / 240, (box[2] + 4) / 320, (box[3] + 4) / 240
    gcs_command(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE, x1, y1, x2, y2, 0)
    assert wait_for(rig, lambda: acks(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE))
    assert acks(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE)[0].result == m.MAV_RESULT_ACCEPTED
    rig.step(n=100)  # 1 s of tracking a moving target
    statuses = rig.gcs_of_type("CAMERA_TRACKING_IMAGE_STATUS")
    assert len(statuses) >= 15, "status not streamed at the requested 20 Hz"
    t_last, last = statuses[-1]
    assert last.tracking_status == m.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
    assert last.tracking_mode == m.CAMERA_TRACKING_MODE_RECTANGLE
    assert last.target_data == m.CAMERA_TRACKING_TARGET_DATA_IN_STATUS
    true = rig.camera_src.true_box(t_last)
    assert abs(last.point_x * 320 - true.cx_px) < 8.0 and abs(last.point_y * 240 - true.cy_px) < 8.0
    assert abs((last.rec_bottom_x - last.rec_top_x) * 320 - 24) < 6
    # the target moved ~60 px during the second: the box followed it
    assert true.cx_px - (box[0] + box[2]) / 2 > 40

    gcs_command(rig, m.MAV_CMD_CAMERA_STOP_TRACKING, 0)
    assert wait_for(rig, lambda: acks(rig, m.MAV_CMD_CAMERA_STOP_TRACKING))
    rig.step(n=10)
    last = rig.gcs_of_type("CAMERA_TRACKING_IMAGE_STATUS")[-1][1]
    assert last.tracking_status == m.CAMERA_TRACKING_STATUS_FLAGS_IDLE
    assert last.tracking_mode == m.CAMERA_TRACKING_MODE_NONE


def test_track_point_starts_tracking(rig):
    rig.step(n=3)
    true = rig.camera_src.true_box(rig.clock.now_s())
    gcs_command(rig, m.MAV_CMD_CAMERA_TRACK_POINT, true.cx_px / 320, true.cy_px / 240, 0.05, 0)
    assert wait_for(rig, lambda: acks(rig, m.MAV_CMD_CAMERA_TRACK_POINT))
    assert acks(rig, m.MAV_CMD_CAMERA_TRACK_POINT)[0].result == m.MAV_RESULT_ACCEPTED
    rig.step(n=20)
    assert rig.companion.supervisor.state.value == "ACTIVE"
    assert rig.companion.pipeline.stats.processed > 3


@pytest.mark.parametrize(
    ("params", "why"),
    [
        ((0.2, 0.2, 1.3, 0.5, 0), "outside 0..1"),
        ((-0.1, 0.2, 0.3, 0.5, 0), "outside 0..1"),
        ((0.4, 0.4, 0.4, 0.6, 0), "zero or negative area"),
        ((0.5, 0.5, 0.3, 0.6, 0), "zero or negative area"),
        ((0.2, 0.2, 0.4, 0.4, 3), "camera id"),
        ((float("nan"), 0.2, 0.4, 0.4, 0), "outside 0..1"),
    ],
)
def test_bad_rectangles_denied_with_statustext(rig, params, why):
    rig.step(n=3)
    gcs_command(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE, *params)
    got = wait_for(rig, lambda: acks(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE))
    assert got and got[0].result == m.MAV_RESULT_DENIED
    texts = [msg.text for _, msg in rig.gcs_of_type("STATUSTEXT")]
    assert any(why in t for t in texts), texts
    assert rig.companion.supervisor.state.value == "IDLE"
    assert rig.companion.pipeline.stats.processed == 0


def test_bad_point_and_stop_with_wrong_camera_denied(rig):
    rig.step(n=3)
    gcs_command(rig, m.MAV_CMD_CAMERA_TRACK_POINT, 0.5, 1.5, 0.1, 0)
    gcs_command(rig, m.MAV_CMD_CAMERA_STOP_TRACKING, 7)
    got = wait_for(rig, lambda: len(rig.gcs_of_type("COMMAND_ACK")) >= 2)
    assert got
    results = {msg.command: msg.result for _, msg in rig.gcs_of_type("COMMAND_ACK")}
    assert results[m.MAV_CMD_CAMERA_TRACK_POINT] == m.MAV_RESULT_DENIED
    assert results[m.MAV_CMD_CAMERA_STOP_TRACKING] == m.MAV_RESULT_DENIED


def test_commands_for_other_components_ignored(rig):
    rig.step(n=3)
    gcs_command(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE, 0.2, 0.2, 0.4, 0.4, 0, target_component=101)
    rig.step(n=20)
    assert not acks(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE)
    assert rig.companion.supervisor.state.value == "IDLE"


def test_camera_component_through_the_autopilot_link():
    """A GCS routed through the autopilot (serial radio): commands arrive on the vehicle link."""
    r = make_rig(14713, 14714, camera_on_vehicle_link=True)
    try:
        # the autopilot forwards the GCS's messages (sysid 255) onto the companion link
        gcs = m.MAVLink(r.autopilot.conn, srcSystem=255, srcComponent=190)
        r.step(n=3)
        n_sent_before = r.companion.vehicle.n_sent
        gcs.command_long_send(
            1, 100, m.MAV_CMD_REQUEST_MESSAGE, 0, m.MAVLINK_MSG_ID_CAMERA_INFORMATION, 0, 0, 0, 0, 0, 0
        )
        gcs.command_long_send(1, 100, m.MAV_CMD_CAMERA_TRACK_RECTANGLE, 0, 0.2, 0.3, 2.0, 0.5, 0, 0, 0)
        t = r.clock.now_s()
        b = r.camera_src.true_box(t).to_corners()
        gcs.command_long_send(
            1,
            100,
            m.MAV_CMD_CAMERA_TRACK_RECTANGLE,
            0,
            b[0] / 320,
            b[1] / 240,
            b[2] / 320,
            b[3] / 240,
            0,
            0,
            0,
        )
        gcs.command_long_send(
            1, 0, m.MAV_CMD_DO_SET_SERVO, 0, 1, 1500, 0, 0, 0, 0, 0
        )  # a broadcast not for us
        r.step(n=30)
        got = {
            mt: [msg for _, msg in r.autopilot.of_type(mt)]
            for mt in ("COMMAND_ACK", "CAMERA_INFORMATION", "HEARTBEAT")
        }
        acks = [(a.command, a.result) for a in got["COMMAND_ACK"]]
        assert (m.MAV_CMD_REQUEST_MESSAGE, m.MAV_RESULT_ACCEPTED) in acks
        assert (m.MAV_CMD_CAMERA_TRACK_RECTANGLE, m.MAV_RESULT_DENIED) in acks
        assert (m.MAV_CMD_CAMERA_TRACK_RECTANGLE, m.MAV_RESULT_ACCEPTED) in acks
        assert all(c != m.MAV_CMD_DO_SET_SERVO for c, _ in acks)
        assert got["CAMERA_INFORMATION"][0].get_srcComponent() == 100
        assert any(h.get_srcComponent() == 100 and h.type == m.MAV_TYPE_CAMERA for h in got["HEARTBEAT"])
        assert r.companion.supervisor.state.value == "ACTIVE"
        # everything sent on the shared link is counted (lockstep relies on it)
        assert r.companion.vehicle.n_sent > n_sent_before
        assert r.companion.vehicle.n_sent == len(r.autopilot.received)
    finally:
        r.close()


# ----- the ACK says whether tracking started ---------------------------------------------------------
class InitFailsTracker(BlobTracker):
    """A tracker whose init raises (a model that cannot run on this frame)."""

    def init(self, frame, box):
        raise RuntimeError("model rejected the template")


def statustexts(rig):
    return [msg.text for _, msg in rig.gcs_of_type("STATUSTEXT")]


def _track_true_box(rig):
    b = rig.camera_src.true_box(rig.clock.now_s()).to_corners()
    gcs_command(
        rig,
        m.MAV_CMD_CAMERA_TRACK_RECTANGLE,
        (b[0] - 4) / 320,
        (b[1] - 4) / 240,
        (b[2] + 4) / 320,
        (b[3] + 4) / 240,
        0,
    )


def test_track_before_any_frame_is_temporarily_rejected_then_accepted_once_frames_flow():
    r = make_rig(47201, 47202)
    try:
        r.camera_src.paused = True  # no frame has arrived yet
        assert wait_for(r, lambda: r.gcs_of_type("HEARTBEAT"), max_steps=50)
        gcs_command(r, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS, 50_000)
        gcs_command(r, m.MAV_CMD_CAMERA_TRACK_RECTANGLE, 0.3, 0.4, 0.4, 0.6, 0)
        got = wait_for(r, lambda: acks(r, m.MAV_CMD_CAMERA_TRACK_RECTANGLE))
        assert got and [a.result for a in got] == [m.MAV_RESULT_TEMPORARILY_REJECTED]
        assert any("no video frame yet" in t for t in statustexts(r)), statustexts(r)
        r.step(n=10)
        assert r.companion.supervisor.state.value == "IDLE" and not r.companion.pipeline.active
        status = r.gcs_of_type("CAMERA_TRACKING_IMAGE_STATUS")
        assert status and status[-1][1].tracking_status == m.CAMERA_TRACKING_STATUS_FLAGS_IDLE

        r.camera_src.paused = False  # frames flow: the same command is accepted
        r.step(n=3)
        _track_true_box(r)
        got = wait_for(r, lambda: acks(r, m.MAV_CMD_CAMERA_TRACK_RECTANGLE)[1:])
        assert got and got[0].result == m.MAV_RESULT_ACCEPTED
        r.step(n=5)
        assert r.companion.supervisor.state.value == "ACTIVE"
        assert r.gcs_of_type("CAMERA_TRACKING_IMAGE_STATUS")[-1][1].tracking_status == (
            m.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
        )
    finally:
        r.close()


def test_track_on_a_stale_frame_is_temporarily_rejected():
    cfg = CompanionConfig()
    cfg.tracking.max_frame_age_s = 0.5
    r = make_rig(47203, 47204, config=cfg)
    try:
        assert wait_for(r, lambda: r.gcs_of_type("HEARTBEAT"), max_steps=50)
        r.camera_src.paused = True  # the video stopped ...
        r.step(n=60)  # ... 0.6 s ago
        gcs_command(r, m.MAV_CMD_CAMERA_TRACK_POINT, 0.5, 0.5, 0.05, 0)
        got = wait_for(r, lambda: acks(r, m.MAV_CMD_CAMERA_TRACK_POINT))
        assert got and got[0].result == m.MAV_RESULT_TEMPORARILY_REJECTED
        assert any("s old" in t and "track rejected" in t for t in statustexts(r)), statustexts(r)
        assert r.companion.supervisor.state.value == "IDLE" and r.companion.stats.track_requests == 0
        r.camera_src.paused = False
        r.step(n=3)
        gcs_command(r, m.MAV_CMD_CAMERA_TRACK_POINT, 0.5, 0.5, 0.05, 0)
        got = wait_for(r, lambda: acks(r, m.MAV_CMD_CAMERA_TRACK_POINT)[1:])
        assert got and got[0].result == m.MAV_RESULT_ACCEPTED
        assert r.companion.supervisor.state.value == "ACTIVE"
    finally:
        r.close()


def test_tracker_init_failure_is_acked_failed_and_tracking_does_not_start():
    r = make_rig(47205, 47206, tracker=InitFailsTracker())
    try:
        assert wait_for(r, lambda: r.gcs_of_type("HEARTBEAT"), max_steps=50)
        gcs_command(r, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS, 50_000)
        _track_true_box(r)
        got = wait_for(r, lambda: acks(r, m.MAV_CMD_CAMERA_TRACK_RECTANGLE))
        assert got and got[0].result == m.MAV_RESULT_FAILED
        assert any("track failed" in t and "model rejected" in t for t in statustexts(r)), statustexts(r)
        r.step(n=20)
        assert r.companion.supervisor.state.value == "IDLE" and not r.companion.pipeline.active
        assert r.gcs_of_type("CAMERA_TRACKING_IMAGE_STATUS")[-1][1].tracking_status == (
            m.CAMERA_TRACKING_STATUS_FLAGS_IDLE
        )
        assert not r.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED")
    finally:
        r.close()


def test_an_unanswered_track_request_is_acked_failed_at_the_next_poll():
    from companion.camera_component import CameraComponent

    cam = CameraComponent("udpout:127.0.0.1:47207", system_id=1, width_px=320, height_px=240)
    gcs_conn = mavutil.mavlink_connection("udpin:127.0.0.1:47207", source_system=255, source_component=190)
    try:
        cam.heartbeat()
        assert gcs_conn.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
        gcs_conn.mav.command_long_send(1, 100, m.MAV_CMD_CAMERA_TRACK_POINT, 0, 0.5, 0.5, 0.1, 0, 0, 0, 0)
        reqs = []
        for _ in range(200):
            reqs = cam.poll(0.0)
            if reqs:
                break
            time.sleep(0.005)
        assert reqs and reqs[0].origin.component_id == 190
        assert gcs_conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2) is None  # not yet
        cam.poll(0.1)  # the owner never answered
        ack = gcs_conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=2)
        assert ack is not None and ack.result == m.MAV_RESULT_FAILED and ack.target_system == 255
    finally:
        cam.close()
        gcs_conn.close()
