"""Ego-motion compensation: a target fixed in the world stays fixed in the stabilised frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.egomotion import CameraPose, EgoMotion
from companion.pipeline import FixedLatency, TrackingPipeline
from companion.sources.base import Frame
from companion.wire import FrameEncoding, FrameHeader
from pvtpp.clock import VirtualClock
from pvtpp.trackers.base import Tracker
from pvtpp.types import Box, TrackerOutput
from tests.companion.doubles import ConstantVelocityPredictor

FX = 320.0


def hdr(
    i: int, gimbal_yaw_deg: float, vehicle_yaw_deg: float = 0.0, gimbal_pitch_deg: float = -30.0
) -> FrameHeader:
    return FrameHeader(
        i,
        0,
        FrameEncoding.BGR8,
        640,
        480,
        FX,
        FX,
        320,
        240,
        0,
        gimbal_pitch_deg,
        gimbal_yaw_deg,
        0,
        0,
        vehicle_yaw_deg,
        0,
        0,
        -20,
        0,
    )


def image_u(target_yaw_deg: float, cam_yaw_deg: float) -> float:
    return 320 + FX * math.tan(math.radians(target_yaw_deg - cam_yaw_deg))


def test_roundtrip_and_world_fixed_target():
    ego = EgoMotion(hdr(0, 0.0))
    for cam in (0.0, 10.0, -25.0):
        pose = CameraPose.from_header(hdr(1, cam, vehicle_yaw_deg=5.0))
        box = Box.from_center((image_u(30.0, cam + 5.0), 200, 20, 20))
        st = ego.to_stable(box, pose)
        assert st.cx_px == pytest.approx(320 + FX * math.radians(30.0))  # same for every camera yaw
        back = ego.to_image(st, pose)
        assert back.cx_px == pytest.approx(box.cx_px) and back.cy_px == pytest.approx(box.cy_px)


class WorldFixedTracker(Tracker):
    """Reports where a world-fixed target (yaw 20 deg) appears for the camera yaw of each frame."""

    name = "test-world-fixed"

    def __init__(self, cam_yaw):
        self.cam_yaw = cam_yaw

    def init(self, frame, box):
        pass

    def track(self, frame):
        i = int(frame[0, 0, 0])
        return TrackerOutput(Box.from_center((image_u(20.0, self.cam_yaw(i)), 240, 20, 20)), 1.0)


@pytest.mark.parametrize("ego", [True, False])
def test_gimbal_stop_does_not_fool_the_predictor(ego):
    """The camera pans at 3 deg/frame, then stops at frame 10; the target never moves."""

    def cam_yaw(i: int) -> float:
        return 3.0 * min(i, 10)

    clock = VirtualClock()
    pipe = TrackingPipeline(
        WorldFixedTracker(cam_yaw),
        ConstantVelocityPredictor(),
        clock,
        latency=FixedLatency(0.0),
        ego_motion=ego,
    )
    frames = []
    for i in range(16):
        img = np.full((480, 640, 3), i, np.uint8)
        frames.append(Frame(i, i / 30, img, hdr(i, cam_yaw(i))))
    pipe.feed(frames[:1])
    pipe.start(frames[0], Box.from_center((image_u(20.0, 0.0), 240, 20, 20)))
    for f in frames[1:]:
        clock.set_s(f.t_capture_s)
        pipe.feed([f])
        pipe.step(clock.now_s())
    # after the stop the forecast sits on the target (in image-space extrapolation too: the last
    # two results are both from the stopped camera), so only the mid-pan check below tells apart
    assert pipe.predict_at(17 / 30).box.cx_px == pytest.approx(image_u(20.0, 30.0), abs=0.5)
    # mid-pan: compensation keeps forecasts on the target while the image moves
    pipe2 = TrackingPipeline(
        WorldFixedTracker(cam_yaw),
        ConstantVelocityPredictor(),
        clock,
        latency=FixedLatency(0.0),
        ego_motion=ego,
    )
    c2 = VirtualClock()
    pipe2.clock = c2
    pipe2.feed(frames[:1])
    pipe2.start(frames[0], Box.from_center((image_u(20.0, 0.0), 240, 20, 20)))
    for f in frames[1:10]:
        c2.set_s(f.t_capture_s)
        pipe2.feed([f])
        pipe2.step(c2.now_s())
    # forecast for frame 12 made at frame 9 with the newest attitude (frame 9's, 27 deg)
    p = pipe2.predict_at(12 / 30).box.cx_px
    at_pose_9 = image_u(20.0, 27.0)
    if ego:
        assert p == pytest.approx(at_pose_9, abs=0.5)  # the world-fixed target, seen with frame 9's attitude
    else:
        assert abs(p - at_pose_9) > 20  # the image-space extrapolation runs on with the pan
