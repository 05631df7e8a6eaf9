"""Live cameras (issue 13, item 4): the MJPEG-over-HTTP source against a local server that stops
and comes back, arrival stamps less the exposure delay, the csi: / gst: pipelines (strings: no
GStreamer here), and a companion that loses its MJPEG camera mid-flight, holds, says so on
MAVLink, reconnects and tracks again after a new TRACK. All waits are on events (frames arrived,
a server connected); the companion runs on a virtual clock."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink import mavutil

from companion.conformance import check_frame_source
from companion.safety import TrackState
from companion.sources import SourceError, open_source
from companion.sources.capture import CSI_DEFAULTS, LiveCaptureSource, check_gstreamer_pipeline, csi_pipeline
from companion.sources.mjpeg import MjpegSource, parse_mjpeg_url
from companion.sources.stamps import ArrivalStamp
from pvtpp.clock import VirtualClock
from tests.companion.doubles import H, W, drain
from tests.companion.harness import gcs_command, make_rig
from tests.companion.mjpeg_server import MjpegServer, jpeg
from tests.companion.test_reliability import SlowCamera

m = mavutil.mavlink
WAIT_S = 10.0  # a stall guard on event waits, never a window a test depends on


def image(i: int) -> np.ndarray:
    img = np.full((H, W, 3), 20, np.uint8)
    img[100:124, 40 + 4 * i : 64 + 4 * i] = 230
    return img


@pytest.fixture
def server():
    s = MjpegServer()
    yield s
    s.stop()


def test_mjpeg_urls_and_their_errors():
    u = parse_mjpeg_url("mjpeg://cam.local:8080/stream?action=stream")
    assert (u.host, u.port, u.path, u.tls) == ("cam.local", 8080, "/stream?action=stream", False)
    assert parse_mjpeg_url("https://10.0.0.2/video").port == 443
    assert parse_mjpeg_url("http://10.0.0.2").path == "/"
    with pytest.raises(SourceError, match="port"):
        parse_mjpeg_url("http://host:99999/x")
    with pytest.raises(SourceError, match="cannot connect"):
        MjpegSource("http://127.0.0.1:9/x", VirtualClock())  # nothing listens on the discard port


def test_parts_with_and_without_length_are_frames_stamped_at_arrival_less_the_delay(server):
    clock = VirtualClock()
    clock.set_s(10.0)
    src = open_source(server.url, clock, exposure=ArrivalStamp(0.030, 0.005))
    try:
        assert isinstance(src, MjpegSource) and src.arrival_stamp == ArrivalStamp(0.030, 0.005)
        server.push(jpeg(image(0)))
        server.push(jpeg(image(1)), with_length=False)
        server.push(b"not a jpeg at all")
        server.push(jpeg(image(2)))
        assert src.wait_arrived(4, WAIT_S)
        frames = src.poll()
        assert [f.frame_index for f in frames] == [0, 1, 3]
        assert all(f.t_capture_s == pytest.approx(9.970) for f in frames)
        assert frames[0].image.shape == (H, W, 3) and frames[0].header is None
        # JPEG is lossy: the bright square is where it was drawn
        assert frames[2].image[112, 60:64].mean() > 180 and frames[2].image[112, 40:44].mean() < 60
        assert src.stats.skipped == {"undecodable": 1}
    finally:
        src.close()


@pytest.fixture
def mjpeg(server):
    """(clock, source) reading ``server`` on a virtual clock."""
    clock = VirtualClock()
    src = MjpegSource(server.url, clock)
    yield clock, src
    src.close()


def test_a_server_that_goes_away_is_a_failure_reopened_when_it_is_back(server, mjpeg):
    _, src = mjpeg
    server.push(jpeg(image(0)))
    assert src.wait_arrived(1, WAIT_S) and len(src.poll()) == 1
    assert src.failure is None
    server.stop()
    assert not src.wait_arrived(2, WAIT_S)  # returns at the failure, not at the guard
    assert "stream ended" in src.failure
    with pytest.raises(SourceError, match="cannot connect"):
        src.reopen()
    server.start()
    src.reopen()
    assert src.failure is None and server.connections == 2
    server.push(jpeg(image(1)))
    assert src.wait_arrived(2, WAIT_S)
    assert [f.frame_index for f in src.poll()] == [1]  # indices go on across reconnections


def test_a_server_that_answers_something_else_is_refused():
    s = MjpegServer(content_type="text/html")
    try:
        with pytest.raises(SourceError, match="multipart"):
            MjpegSource(s.url, VirtualClock())
    finally:
        s.stop()


def test_the_mjpeg_source_keeps_the_frame_source_contract(server, mjpeg):
    clock, src = mjpeg

    def deliver() -> None:
        n = src.n_arrived
        server.push(jpeg(image(n % 20)))
        assert src.wait_arrived(n + 1, WAIT_S)
        clock.advance_s(1 / 30)

    deliver()
    frames = check_frame_source(src, deliver, min_frames=5)
    assert [f.frame_index for f in frames] == [0, 1, 2, 3, 4]


def test_csi_builds_the_nvargus_pipeline():
    assert csi_pipeline("0") == (
        "nvarguscamerasrc sensor-id=0 ! "
        "video/x-raw(memory:NVMM),width=1920,height=1080,framerate=30/1,format=NV12 ! "
        "nvvidconv flip-method=0 ! video/x-raw,width=1920,height=1080,format=BGRx ! "
        "videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1 sync=false"
    )
    p = csi_pipeline("1?width=1280&height=720&fps=60&flip=2")
    assert p.startswith("nvarguscamerasrc sensor-id=1 ! ")
    assert "width=1280,height=720,framerate=60/1" in p and "flip-method=2" in p
    assert set(CSI_DEFAULTS) == {"width", "height", "fps", "flip"}
    for bad, why in (
        ("x", "SENSOR_ID"),
        ("0?zoom=2", "unknown option"),
        ("0?fps=abc", "whole number"),
        ("0?flip=9", "flip"),
    ):
        with pytest.raises(SourceError, match=why):
            csi_pipeline(bad)


def test_gstreamer_pipelines_are_checked_before_opening():
    with pytest.raises(SourceError, match="must end in appsink"):
        check_gstreamer_pipeline("videotestsrc ! autovideosink")
    # the pip OpenCV here has no GStreamer: said in one line, for gst: and csi: alike
    for url in ("gst:videotestsrc ! videoconvert ! appsink", "csi:0"):
        with pytest.raises(SourceError, match="no GStreamer"):
            open_source(url, VirtualClock())


def test_device_and_rtsp_urls_go_to_the_capture_source_with_their_exposure_delay(monkeypatch):
    opened = []

    class FakeCap:
        def isOpened(self):
            return True

        def read(self):
            return False, None

        def release(self):
            pass

    def fake_open(self):
        opened.append(self.target)
        return FakeCap()

    monkeypatch.setattr(LiveCaptureSource, "_open", fake_open)
    stamp = ArrivalStamp(0.02, 0.004)
    for url, target in (
        ("device:0", 0),
        ("/dev/video2", "/dev/video2"),
        ("rtsp://cam/live", "rtsp://cam/live"),
    ):
        src = open_source(url, VirtualClock(), exposure=stamp, stamp="synced", fps=30.0)
        try:
            assert isinstance(src, LiveCaptureSource) and src.arrival_stamp == stamp
        finally:
            src.close()
        assert opened[-1] == target


# ----- the companion loses its MJPEG camera mid-flight -------------------------------------------------
class ServedCamera:
    """Feeds the slow synthetic target (3 px/s: in view for the whole test) to an MJPEG server at 30 fps of the rig's virtual clock and waits
    (events) until the companion's source holds each frame before the rig steps."""

    def __init__(self, rig, server: MjpegServer, source: MjpegSource) -> None:
        self.rig, self.server, self.source = rig, server, source
        self.synthetic = SlowCamera(rig.clock)
        self.t_next = 0.0
        self.serving = True

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            t = self.rig.clock.now_s()
            if self.serving and self.source.failure is None and t >= self.t_next - 1e-9:
                self.server.push(jpeg(self.synthetic.image_at(t)))
                assert self.source.wait_arrived(self.source.n_arrived + 1, WAIT_S) or self.source.failure
                self.t_next += 1 / 30
            self.rig.step()


def texts(rig) -> list[str]:
    return [msg.text for _, msg in rig.gcs_of_type("STATUSTEXT")]


def moving(sp) -> bool:
    return any(abs(v) > 1e-9 for v in (sp.vx, sp.vy, sp.vz, sp.yaw_rate))


def test_mjpeg_camera_lost_mid_flight_holds_says_so_reconnects_and_tracks_after_a_new_track(server):
    rig = make_rig(14841, 14842)
    src = MjpegSource(server.url, rig.clock)
    rig.companion.source = src
    cam = ServedCamera(rig, server, src)
    sup = rig.companion.supervisor
    try:
        cam.step(5)
        box = cam.synthetic.true_box(rig.clock.now_s())
        assert rig.companion.request_track(box, rig.clock.now_s())
        cam.step(100)
        assert sup.state == TrackState.ACTIVE
        # the camera drops off the network
        server.stop()
        cam.serving = False
        t_lost = rig.clock.now_s()
        cam.step(300)  # 3 s: failed, coasting, holding; reconnections refused meanwhile
        said = texts(rig)
        assert any(t.startswith("camera failed, retrying: stream ended") for t in said), said
        assert "camera still down, retrying" in said
        assert any("video lost: holding" in t for t in said), said
        assert sup.state == TrackState.LOST
        held = [sp for t, sp in rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED") if t > t_lost + 2.2]
        assert held and not any(moving(sp) for sp in held), "not holding while the camera is down"
        # it comes back: reconnected at the next back-off retry, frames again
        server.start()
        cam.serving = True
        cam.t_next = rig.clock.now_s()
        for _ in range(1000):
            cam.step()
            if "camera reopened" in texts(rig):
                break
        assert "camera reopened" in texts(rig) and server.connections == 2
        cam.step(20)
        assert rig.companion.recovery.failure is None and rig.companion.stats.source_failures == 1
        # the GCS sends a new TRACK: accepted, and the companion follows the target again
        t = rig.clock.now_s()
        b = cam.synthetic.true_box(t).to_corners()
        x1, y1, x2, y2 = (b[0] - 4) / W, (b[1] - 4) / H, (b[2] + 4) / W, (b[3] + 4) / H
        gcs_command(rig, m.MAV_CMD_CAMERA_TRACK_RECTANGLE, x1, y1, x2, y2, 0)
        acks = []
        for _ in range(200):
            cam.step()
            acks = [
                msg
                for _, msg in rig.gcs_of_type("COMMAND_ACK")
                if msg.command == m.MAV_CMD_CAMERA_TRACK_RECTANGLE
            ]
            if acks:
                break
        assert acks and acks[0].result == m.MAV_RESULT_ACCEPTED
        t_track = rig.clock.now_s()
        cam.step(100)
        assert sup.state == TrackState.ACTIVE
        after = [sp for tt, sp in rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED") if tt > t_track]
        assert any(moving(sp) for sp in after), "not following after the new TRACK"
        obs = rig.companion.pipeline.last_valid
        assert obs.t_capture_s > t_track and obs.output is not None
        true = cam.synthetic.true_box(obs.t_capture_s)
        assert abs(obs.output.box.cx_px - true.cx_px) < 8 and abs(obs.output.box.cy_px - true.cy_px) < 8
    finally:
        rig.gcs_msgs.extend((rig.clock.now_s(), msg) for msg in drain(rig.gcs))
        rig.close()


def _mjpeg_companion_config(server, tmp_path, port: int, **camera):
    """A companion on the MJPEG server's stream (no GCS, opencv-mil, no predictor, 45 ms)."""
    from companion.config import (
        CameraConfig,
        CompanionConfig,
        GcsConfig,
        LogConfig,
        TrackingConfig,
        VehicleLinkConfig,
    )

    return CompanionConfig(
        vehicle=VehicleLinkConfig(url=f"udpin:127.0.0.1:{port}"),
        camera=CameraConfig(url=server.url, **camera),
        gcs=GcsConfig(enabled=False),
        tracking=TrackingConfig(tracker="opencv-mil", predictor="none", latency="45ms"),
        log=LogConfig(path=str(tmp_path / "f.jsonl")),
    )


def test_a_companion_built_on_an_mjpeg_url_stamps_with_the_configured_delay_and_logs_it(server, tmp_path):
    from companion.factory import build_companion
    from pvtpp.records.flightlog import read_flight_log

    cfg = _mjpeg_companion_config(
        server, tmp_path, 14851, exposure_delay_ms=30.0, exposure_delay_uncertainty_ms=4.0
    )
    clock = VirtualClock()
    clock.set_s(5.0)
    comp = build_companion(cfg, clock)
    try:
        assert isinstance(comp.source, MjpegSource)
        server.push(jpeg(image(0)))
        assert comp.source.wait_arrived(1, WAIT_S)
        comp.step()
        assert comp.newest is not None and comp.newest.t_capture_s == pytest.approx(4.970)
    finally:
        comp.close()
    other = read_flight_log(tmp_path / "f.jsonl").other_records
    assert {
        "type": "camera_stamp",
        "frame_index": 0,
        "stamp": "arrival",
        "delay_s": 0.03,
        "uncertainty_s": 0.004,
    } in other
    # a headerless frame and no autopilot telemetry yet: said in the log, the frame used without attitude
    assert {"type": "attitude_source", "frame_index": 0, "source": "none"} in other


def test_a_companion_reading_only_frame_headers_buffers_no_telemetry(server, tmp_path):
    from companion.factory import build_companion
    from pvtpp.records.flightlog import read_flight_log

    comp = build_companion(
        _mjpeg_companion_config(server, tmp_path, 14852, attitude="header"), VirtualClock()
    )
    try:
        assert comp.vehicle.attitude is None
        server.push(jpeg(image(0)))
        assert comp.source.wait_arrived(1, WAIT_S)
        comp.step()
        assert comp.newest is not None and comp.newest.header is None
    finally:
        comp.close()
    other = read_flight_log(tmp_path / "f.jsonl").other_records
    assert {"type": "attitude_source", "frame_index": 0, "source": "none"} in other
