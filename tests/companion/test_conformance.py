"""The plug-in contracts (companion.conformance) over every frame source and vehicle backend that
runs here: synthetic, video file, flight replay and zenoh sources; the pymavlink link against a
fake autopilot and against the real simulator, the MAVSDK link (chosen by its URL) against the fake.
The checks themselves fail on broken plug-ins (the last tests)."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from companion.conformance import ConformanceError, check_frame_source, check_vehicle_link
from companion.sources import open_source
from companion.sources.base import Frame, FrameSource, RawFrame
from companion.vehicle import open_link
from companion.vehicle.base import VehicleLink
from companion.wire import encode_frame
from pvtpp.clock import MonotonicClock, VirtualClock
from tests.companion.doubles import FakeAutopilot, SyntheticCamera, frame_header, zenoh_camera

W, H = 64, 48


# ----- frame sources -----------------------------------------------------------------------------------
def test_synthetic_camera_conforms():
    clock = VirtualClock()
    src = SyntheticCamera(clock, bad_frames={3: np.zeros((2, 2), np.uint8)})
    frames = check_frame_source(src, lambda: clock.advance_s(1 / 30), min_frames=10)
    assert [f.frame_index for f in frames] == [0, 1, 2, 4, 5, 6, 7, 8, 9, 10]  # frame 3 skipped
    assert src.stats.skipped == {"wrong_shape": 1}


def test_video_file_conforms_to_its_end(video):
    clock = VirtualClock()
    src = open_source(f"file:{video}", clock)
    try:
        frames = check_frame_source(src, lambda: clock.advance_s(0.1), min_frames=12)
        assert [f.frame_index for f in frames] == list(range(12))
        clock.advance_s(0.1)
        assert check_frame_source(src, min_frames=0) == [] and src.exhausted()  # and then it ends
        assert frames[5].t_capture_s == pytest.approx(0.5)
    finally:
        src.close()


def test_replay_conforms(replay_url):
    clock = VirtualClock(10_000_000_000)
    src = open_source(replay_url, clock)
    try:
        frames = check_frame_source(src, lambda: clock.advance_s(0.1), min_frames=3)
        assert [(f.frame_index, round(f.t_capture_s, 6)) for f in frames] == [(2, 10.0), (5, 10.3), (9, 10.7)]
    finally:
        src.close()


def test_zenoh_source_conforms():
    with zenoh_camera(47301, VirtualClock(5_000_000_000), stamp="sender") as (src, pub):
        sent = [0]

        def publish_next():  # one frame per poll; the source has it before the poll
            i = sent[0]
            pub.put(encode_frame(frame_header(i, W, H), np.full((H, W, 3), i, np.uint8)))
            if i == 2:
                pub.put(b"not a frame")  # counted as received and skipped
            sent[0] += 1
            assert src.wait_arrived(sent[0] + (1 if i >= 2 else 0), 5.0)

        publish_next()
        frames = check_frame_source(src, publish_next, min_frames=5)
        assert [f.frame_index for f in frames] == [0, 1, 2, 3, 4]
        assert [int(f.image[0, 0, 0]) for f in frames] == [0, 1, 2, 3, 4]
        assert frames[4].header is not None and frames[4].t_capture_s == pytest.approx(4 * 0.033333333)
        assert src.stats.skipped == {"undecodable": 1}


class _Backwards(FrameSource):
    """Breaks the contract: overrides poll() and hands out frame indices that go back."""

    def __init__(self) -> None:
        super().__init__((H, W))
        self._k = 0

    def _poll_raw(self) -> list[RawFrame]:
        return []

    def poll(self) -> list[Frame]:
        self._k += 1
        self.stats.received += 1
        self.stats.delivered += 1
        return [Frame(10 - self._k, float(self._k), np.zeros((H, W, 3), np.uint8))]


class _Miscounting(SyntheticCamera):
    """Breaks the contract: skips a frame without counting it."""

    def poll(self) -> list[Frame]:
        frames = super().poll()
        self.stats.received += 1  # one more received, neither delivered nor skipped
        return frames


def test_the_frame_source_check_catches_broken_sources():
    with pytest.raises(ConformanceError, match="_Backwards: frame indices must increase: 8 after 9"):
        check_frame_source(_Backwards(), min_frames=3)
    clock = VirtualClock()
    with pytest.raises(ConformanceError, match=r"_Miscounting: stats: \d+ received but"):
        check_frame_source(_Miscounting(clock), lambda: clock.advance_s(1 / 30), min_frames=3)
    stopped = SyntheticCamera(VirtualClock())
    stopped.paused = True  # delivers nothing
    with pytest.raises(ConformanceError, match="delivered 0 of the 2 frames asked for in 5 polls"):
        check_frame_source(stopped, min_frames=2, max_polls=5)


# ----- vehicle links -----------------------------------------------------------------------------------
def _fake_autopilot_advance(ap: FakeAutopilot):
    def advance() -> None:
        ap.heartbeat()
        ap.telemetry()
        time.sleep(0.002)  # loopback UDP delivers; the check polls again either way

    return advance


def test_pymavlink_link_conforms_against_a_fake_autopilot():
    link = open_link("udpin:127.0.0.1:47302", MonotonicClock(), system_id=1, component_id=191)
    ap = FakeAutopilot(47302, "ardupilot")
    try:
        assert type(link).__name__ == "MavlinkVehicleLink"  # a pymavlink URL picks pymavlink
        check_vehicle_link(link, _fake_autopilot_advance(ap))
        assert link.state.autopilot == "ardupilot" and link.state.down_m == -20.0
    finally:
        link.close()
        ap.close()


def test_pymavlink_link_conforms_against_the_simulator():
    from flight_sim.serve import ServeConfig, SimServer

    srv = SimServer(ServeConfig(mavlink=("udpout:127.0.0.1:47303",), camera=False, duration_s=120))
    link = open_link("udpin:127.0.0.1:47303", MonotonicClock(), system_id=1, component_id=191)
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    try:
        check_vehicle_link(link, lambda: time.sleep(0.01), max_polls=3000)
        assert link.state.autopilot == "px4"
    finally:
        srv.stop()
        th.join(timeout=5)
        srv.close()
        link.close()


def test_mavsdk_link_conforms_against_a_fake_autopilot():
    link = open_link("udpin://127.0.0.1:47304", MonotonicClock(), system_id=1, component_id=191)
    ap = FakeAutopilot(47304, "px4")
    try:
        assert type(link).__name__ == "MavsdkVehicleLink"  # a MAVSDK URL picks MAVSDK
        check_vehicle_link(link, _fake_autopilot_advance(ap), max_polls=3000)
        assert link.state.autopilot == "px4"
    finally:
        link.close()
        ap.close()


class _StubLink(VehicleLink):
    """A link with no transport; subclasses break one rule each."""

    def poll(self, now_s):
        self.state.t_last_heartbeat_s = now_s
        self.state.autopilot = "px4"

    def heartbeat(self, now_s):
        self.n_sent += 1

    def send_velocity(self, sp, now_s):
        if not all(math.isfinite(v) for v in sp.values()):
            from companion.vehicle.base import LinkError

            raise LinkError("non-finite")
        self.n_sent += 1

    def send_gimbal(self, sp, now_s):
        from companion.vehicle.base import LinkError

        raise LinkError("no gimbal")

    def take_gimbal_control(self, now_s):
        pass

    def engage(self, now_s):
        pass


class _OwnClock(_StubLink):
    def poll(self, now_s):
        super().poll(time.monotonic())


class _SendsNan(_StubLink):
    def send_velocity(self, sp, now_s):
        self.n_sent += 1


class _RaisesValueError(_StubLink):
    def send_follow_target(self, fix, now_s):
        raise ValueError("nan")


def test_the_vehicle_link_check_catches_broken_links():
    check_vehicle_link(_StubLink(), lambda: None)  # the stub itself conforms
    with pytest.raises(
        ConformanceError, match=r"_OwnClock: the heartbeat is stamped .*\(a clock of its own\?\)"
    ):
        check_vehicle_link(_OwnClock(), lambda: None)
    with pytest.raises(
        ConformanceError, match="_SendsNan: a non-finite velocity setpoint must raise LinkError"
    ):
        check_vehicle_link(_SendsNan())
    with pytest.raises(
        ConformanceError, match="a non-finite FOLLOW_TARGET must raise LinkError, raised ValueError"
    ):
        check_vehicle_link(_RaisesValueError())
