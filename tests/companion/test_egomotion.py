"""Ego-motion compensation: a target fixed in the world stays fixed in the stabilised frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.egomotion import MAX_OFFSET_HALF_DIAGONALS, CameraPose, EgoMotion
from companion.pipeline import FixedLatency, TrackingPipeline
from companion.sources.base import Frame
from companion.wire import CameraIntrinsics, FrameEncoding, FrameHeader
from pvtpp.clock import VirtualClock
from pvtpp.trackers.base import Tracker
from pvtpp.types import Box, Prediction, PredictionSource, TrackerOutput
from tests.companion.doubles import ConstantVelocityPredictor

FX = 320.0


def hdr(
    i: int, gimbal_yaw_deg: float, vehicle_yaw_deg: float = 0.0, gimbal_pitch_deg: float = -30.0
) -> FrameHeader:
    intr = CameraIntrinsics(640, 480, FX, FX, 320, 240)
    return FrameHeader.at_pose(
        i,
        0,
        FrameEncoding.BGR8,
        intr,
        (0, gimbal_pitch_deg, gimbal_yaw_deg),
        (0, 0, vehicle_yaw_deg),
        (0, 0, -20),
    )


PITCH = -30.0  # camera elevation in every frame of these tests


def project(
    az_deg: float, el_deg: float, cam_yaw_deg: float, cam_pitch_deg: float = PITCH
) -> tuple[float, float]:
    """Pinhole pixel of the world direction (az, el) for a camera at (yaw, pitch), roll 0.

    Written independently of companion.egomotion: rotate the NED direction into the camera's
    (forward, right, down) axes with numpy and divide by the forward component."""
    a, e = math.radians(az_deg), math.radians(el_deg)
    w = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), -math.sin(e)])
    y, p = math.radians(cam_yaw_deg), math.radians(cam_pitch_deg)
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    f, r, d = (rz @ ry).T @ w
    assert f > 0
    return 320 + FX * r / f, 240 + FX * d / f


def image_u(target_yaw_deg: float, cam_yaw_deg: float) -> float:
    """u of a target at the camera's elevation, ``target_yaw_deg`` in azimuth."""
    return project(target_yaw_deg, PITCH, cam_yaw_deg)[0]


def image_v(target_yaw_deg: float, cam_yaw_deg: float) -> float:
    return project(target_yaw_deg, PITCH, cam_yaw_deg)[1]


def test_roundtrip_and_world_fixed_target():
    ego = EgoMotion(hdr(0, 0.0))
    stable = []
    for cam_yaw, cam_pitch in ((0.0, PITCH), (10.0, PITCH), (-25.0, PITCH), (3.0, -45.0), (-8.0, -12.0)):
        # the header splits the camera yaw between vehicle (5 deg) and gimbal
        pose = CameraPose.from_header(hdr(1, cam_yaw - 5.0, vehicle_yaw_deg=5.0, gimbal_pitch_deg=cam_pitch))
        u, v = project(12.0, -35.0, cam_yaw, cam_pitch)
        box = Box.from_center((u, v, 20, 20))
        st = ego.to_stable(box, pose)
        stable.append((st.cx_px, st.cy_px))
        back = ego.to_image(st, pose)
        assert back.cx_px == pytest.approx(u, abs=1e-6) and back.cy_px == pytest.approx(v, abs=1e-6)
        assert (back.w_px, back.h_px) == (20, 20)
    # a world-fixed direction has one stabilised position whatever the camera does
    for su, sv in stable[1:]:
        assert su == pytest.approx(stable[0][0], abs=1e-6) and sv == pytest.approx(stable[0][1], abs=1e-6)
    # its scale: 12 deg of azimuth at the reference elevation -30 deg is fx * cos(30 deg) * 12 deg
    # (a yaw-only model would say fx * 12 deg, 15 % more), 5 deg lower is fy * 5 deg
    assert stable[0][0] == pytest.approx(320 + FX * math.cos(math.radians(30)) * math.radians(12), abs=1e-6)
    assert stable[0][1] == pytest.approx(240 + FX * math.radians(5), abs=1e-6)


def test_near_the_reference_a_stabilised_pixel_is_an_image_pixel():
    ego = EgoMotion(hdr(0, 0.0))
    pose = ego.ref
    for du, dv in ((3.0, 0.0), (0.0, -4.0), (2.0, 2.0)):
        st = ego.to_stable(Box.from_center((320 + du, 240 + dv, 10, 10)), pose)
        assert st.cx_px - 320 == pytest.approx(du, rel=2e-3, abs=0.02)  # second order: 0.01 px
        assert st.cy_px - 240 == pytest.approx(dv, rel=2e-3, abs=0.02)  # second order: 0.01 px


def test_a_direction_behind_the_camera_lands_outside_the_image():
    ego = EgoMotion(hdr(0, 0.0))
    st = ego.to_stable(Box.from_center((320, 240, 10, 10)), ego.ref)
    turned = CameraPose.from_header(hdr(1, 170.0))  # the target is now behind
    out = ego.to_image(st, turned)
    assert not (0 <= out.cx_px <= 640 and 0 <= out.cy_px <= 480)
    # far outside, but bounded (it was ~10^5 px away): at most 4 half-diagonals from the centre
    r_max = MAX_OFFSET_HALF_DIAGONALS * math.hypot(320, 240)
    assert math.hypot(out.cx_px - 320, out.cy_px - 240) == pytest.approx(r_max)


def test_directions_far_off_the_axis_keep_their_side_and_stay_bounded():
    ego = EgoMotion(hdr(0, 0.0))
    st = ego.to_stable(Box.from_center((320, 240, 10, 10)), ego.ref)
    r_max = MAX_OFFSET_HALF_DIAGONALS * math.hypot(320, 240)
    for yaw_deg, side in ((88.0, -1.0), (-88.0, 1.0), (120.0, -1.0), (-150.0, 1.0)):
        out = ego.to_image(st, CameraPose.from_header(hdr(1, yaw_deg)))
        du = out.cx_px - 320
        assert math.copysign(1.0, du) == side, (yaw_deg, du)  # the side it lies on, never mirrored
        assert math.hypot(du, out.cy_px - 240) <= r_max + 1e-6
    near = ego.to_image(st, CameraPose.from_header(hdr(1, 10.0)))  # in view: unchanged by the bound
    assert 0 <= near.cx_px <= 640 and math.hypot(near.cx_px - 320, near.cy_px - 240) < r_max / 4


def test_a_target_followed_round_a_full_turn_moves_on_in_the_stabilised_frame():
    """The camera pans round 1.5 turns keeping the target at the image centre: its stabilised
    centre moves on by the same step every frame (wrapped it would jump back a full turn, ~1,740 px
    of P_M's input, when the target passes half a turn from the reference), and maps back to the
    image centre; one step extrapolated lands where the target then is."""
    ego = EgoMotion(hdr(0, 0.0))
    step_deg = 15.0
    step_px = ego.view.s_az_px * math.radians(step_deg)
    us = []
    for i in range(37):  # 0 .. 540 deg
        pose = CameraPose.from_header(hdr(i, step_deg * i))
        st = ego.to_stable(Box.from_center((320, 240, 10, 10)), pose)
        us.append(st.cx_px)
        back = ego.to_image(st, pose)
        assert back.cx_px == pytest.approx(320, abs=1e-6) and back.cy_px == pytest.approx(240, abs=1e-6)
        if i:
            ahead = Box.from_center((st.cx_px + step_px, st.cy_px, 10, 10))  # a CV forecast
            nxt = CameraPose.from_header(hdr(i + 1, step_deg * (i + 1)))
            assert ego.to_image(ahead, nxt).cx_px == pytest.approx(320, abs=1e-6)
    steps = np.diff(us)
    assert np.allclose(steps, step_px, atol=1e-6), steps.min()
    assert us[-1] - us[0] == pytest.approx(3 * math.pi * ego.view.s_az_px)


def fly_pan(pipe, frames, clock):
    """Start ``pipe`` on frame 0's world-fixed target and feed the other frames at their times."""
    pipe.feed(frames[:1])
    pipe.start(frames[0], Box.from_center((image_u(20.0, 0.0), image_v(20.0, 0.0), 20, 20)))
    for f in frames[1:]:
        clock.set_s(f.t_capture_s)
        pipe.feed([f])
        pipe.step(clock.now_s())


def pan_frames(n, cam_yaw):
    return [Frame(i, i / 30, np.full((480, 640, 3), i, np.uint8), hdr(i, cam_yaw(i))) for i in range(n)]


class WorldFixedTracker(Tracker):
    """Reports where a world-fixed target (yaw 20 deg) appears for the camera yaw of each frame."""

    name = "test-world-fixed"

    def __init__(self, cam_yaw):
        self.cam_yaw = cam_yaw

    def init(self, frame, box):
        pass

    def track(self, frame):
        i = int(frame[0, 0, 0])
        c = self.cam_yaw(i)
        return TrackerOutput(Box.from_center((image_u(20.0, c), image_v(20.0, c), 20, 20)), 1.0)


@pytest.mark.parametrize("ego", [True, False])
def test_gimbal_stop_does_not_fool_the_predictor(ego):
    """The camera pans at 3 deg/frame, then stops at frame 10; the target never moves."""

    def cam_yaw(i: int) -> float:
        return 3.0 * min(i, 10)

    def pan_pipeline(clock: VirtualClock) -> TrackingPipeline:
        return TrackingPipeline(
            WorldFixedTracker(cam_yaw),
            ConstantVelocityPredictor(),
            clock,
            latency=FixedLatency(0.0),
            ego_motion=ego,
        )

    clock = VirtualClock()
    pipe = pan_pipeline(clock)
    frames = pan_frames(16, cam_yaw)
    fly_pan(pipe, frames, clock)
    # after the stop the forecast sits on the target (in image-space extrapolation too: the last
    # two results are both from the stopped camera), so only the mid-pan check below tells apart
    assert pipe.predict_at(17 / 30).box.cx_px == pytest.approx(image_u(20.0, 30.0), abs=0.5)
    # mid-pan: compensation keeps forecasts on the target while the image moves
    c2 = VirtualClock()
    pipe2 = pan_pipeline(c2)
    fly_pan(pipe2, frames[:10], c2)
    # forecast for frame 12 made at frame 9 with the newest attitude (frame 9's, 27 deg)
    p = pipe2.predict_at(12 / 30).box.cx_px
    at_pose_9 = image_u(20.0, 27.0)
    if ego:
        assert p == pytest.approx(at_pose_9, abs=0.5)  # the world-fixed target, seen with frame 9's attitude
    else:
        assert abs(p - at_pose_9) > 20  # the image-space extrapolation runs on with the pan


class HintedWorldFixedTracker(WorldFixedTracker):
    """Records the search centre it is given before each track."""

    name = "test-hinted"
    accepts_search_centre = True

    def __init__(self, cam_yaw):
        super().__init__(cam_yaw)
        self.hints = []

    def set_search_centre(self, cx, cy):
        self.hints.append((cx, cy))

    def track(self, frame):
        self.hints.append(("frame", int(frame[0, 0, 0])))
        return super().track(frame)


@pytest.mark.parametrize("ego", [True, False])
def test_the_pre_forecast_centres_the_search_in_the_frames_own_pixels(ego):
    """pvt-dual-kf's pre-forecast reaches the tracker as a search centre in the pixels of the frame
    it will search; with ego-motion it is exact from the start, without it the image-space filter
    first has to learn the pan's velocity."""
    from pvtpp.predictors.kalman import DualKalmanPredictor

    def cam_yaw(i: int) -> float:
        return 2.0 * i  # a steady pan; the target never moves

    tracker = HintedWorldFixedTracker(cam_yaw)
    clock = VirtualClock()
    pipe = TrackingPipeline(
        tracker, DualKalmanPredictor(30.0), clock, latency=FixedLatency(0.0), ego_motion=ego
    )
    fly_pan(pipe, pan_frames(12, cam_yaw), clock)
    pairs = [(tracker.hints[k - 1], h[1]) for k, h in enumerate(tracker.hints) if h[0] == "frame" and k > 0]
    assert len(pairs) >= 10 and all(isinstance(h[0], float) for h, _ in pairs)  # a hint before every track
    errs = [abs(h[0] - image_u(20.0, cam_yaw(i))) for h, i in pairs if i >= 4]
    if ego:
        assert max(errs) < 0.01  # the world-fixed target, drawn with the frame's own attitude
    else:
        assert max(errs) > 1.0  # the image-space KF is catching up with the pan


@pytest.mark.parametrize(("mode", "hinted"), [("pre-forecast", False), ("forecast", True), ("off", False)])
def test_search_hint_modes_for_a_post_forecasting_predictor(mode, hinted):
    """pvtpp-style predictors have no pre-forecaster: only search_hint="forecast" uses their forecast."""
    tracker = HintedWorldFixedTracker(lambda i: 2.0 * i)
    clock = VirtualClock()
    pipe = TrackingPipeline(
        tracker,
        ConstantVelocityPredictor(),
        clock,
        latency=FixedLatency(0.0),
        ego_motion=True,
        search_hint=mode,
    )
    fly_pan(pipe, pan_frames(6, lambda i: 2.0 * i), clock)
    n_hints = sum(1 for h in tracker.hints if h[0] != "frame")
    assert (n_hints >= 4) if hinted else (n_hints == 0)
    with pytest.raises(ValueError, match="search_hint"):
        TrackingPipeline(tracker, ConstantVelocityPredictor(), clock, search_hint="sometimes")


def test_forecast_hint_is_a_forecast_not_the_tracker_or_init_box():
    """`none` answers with the init box, then the tracker's: neither is a forecast, so the tracker
    keeps its own search centre (pysot's init centre is x + (w - 1) / 2, not the box's x + w / 2)."""
    from pvtpp.predictors.none import NoPredictor

    tracker = HintedWorldFixedTracker(lambda i: 2.0 * i)
    clock = VirtualClock()
    pipe = TrackingPipeline(
        tracker, NoPredictor(), clock, latency=FixedLatency(0.0), ego_motion=True, search_hint="forecast"
    )
    fly_pan(pipe, pan_frames(6, lambda i: 2.0 * i), clock)
    assert sum(1 for h in tracker.hints if h[0] != "frame") == 0


@pytest.mark.parametrize(("shift_px", "used"), [(0.0, True), (1000.0, False)])
def test_a_forecast_outside_the_frame_is_no_search_centre(shift_px, used):
    """A forecast gone wild (far outside the image, as one drawn behind the camera is) does not move
    the search: the tracker keeps its own centre and the pipeline counts it."""

    def moved(b):
        return Box(b.x_px + shift_px, b.y_px, b.w_px, b.h_px)

    class Shifted(ConstantVelocityPredictor):
        def predict(self, target_frames):
            out = super().predict(target_frames)
            return [
                Prediction(
                    p.target_frame, moved(p.box), PredictionSource.PREDICTOR, p.based_on_frame, p.t_made_s
                )
                for p in out
            ]

    tracker = HintedWorldFixedTracker(lambda i: 2.0 * i)
    clock = VirtualClock()
    pipe = TrackingPipeline(
        tracker, Shifted(), clock, latency=FixedLatency(0.0), ego_motion=True, search_hint="forecast"
    )
    fly_pan(pipe, pan_frames(6, lambda i: 2.0 * i), clock)
    n_hints = sum(1 for h in tracker.hints if h[0] != "frame")
    assert n_hints == pipe.stats.hints_used
    if used:
        assert n_hints >= 4 and pipe.stats.hints_off_frame == 0
    else:
        assert n_hints == 0 and pipe.stats.hints_off_frame >= 4
