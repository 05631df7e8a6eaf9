"""The world-frame target estimate: boxes of a target whose ground velocity is known, drawn by the
simulator's own camera model, give back that velocity (a wrong sign or frame would not)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.config import CompanionConfig
from companion.control import FollowConfig, TargetEstimate, VehicleFollower
from companion.pipeline import Observation
from companion.safety import TrackState
from companion.setpoint_policy import SetpointPolicy
from companion.sources.base import Frame
from companion.stats import CompanionStats
from companion.target_state import TargetStateConfig, TargetTracker, ground_fix
from companion.vehicle.base import VehicleState
from companion.wire import CameraIntrinsics, FrameEncoding, FrameHeader
from flight_sim.scene.camera import camera_pose_from_gimbal, project_points
from pvtpp.types import Box, Prediction, PredictionSource, TrackerOutput

INTR = CameraIntrinsics(640, 480, 400.0, 400.0, 320.0, 240.0)
FPS = 30.0


def header(
    i: int, vehicle: tuple[float, float, float], yaw_deg: float, g_pitch: float, g_yaw: float
) -> FrameHeader:
    return FrameHeader.at_pose(
        i, round(i / FPS * 1e9), FrameEncoding.BGR8, INTR, (0.0, g_pitch, g_yaw), (0.0, 0.0, yaw_deg), vehicle
    )


def box_of(target_ne: tuple[float, float], h: FrameHeader) -> Box:
    pose = camera_pose_from_gimbal(
        (h.vehicle_north_m, h.vehicle_east_m, h.vehicle_down_m),
        h.vehicle_roll_deg,
        h.vehicle_pitch_deg,
        h.vehicle_yaw_deg,
        h.gimbal_roll_deg,
        h.gimbal_pitch_deg,
        h.gimbal_yaw_deg,
    )
    uv, ok = project_points(pose, INTR, np.array([[target_ne[0], target_ne[1], 0.0]]))
    assert ok[0]
    return Box.from_center((float(uv[0, 0]), float(uv[0, 1]), 30.0, 20.0))


def fly(v_target: tuple[float, float], seconds: float = 2.0, noise_px: float = 0.0) -> TargetTracker:
    """A vehicle flying north-east at 2 m/s, yawed 40 deg, gimbal yawed 25 deg and pitched down 35 deg,
    watching a target that starts 25 m ahead and drives at ``v_target``."""
    rng = np.random.default_rng(3)
    est = TargetTracker(TargetStateConfig())
    for i in range(int(seconds * FPS)):
        t = i / FPS
        vehicle = (2.0 * t, 2.0 * t, -20.0)
        target = (20.0 + v_target[0] * t, 18.0 + v_target[1] * t)
        h = header(i, vehicle, 40.0, -35.0, 25.0 + 3.0 * math.sin(t))
        est.note_frame(h)
        b = box_of(target, h)
        if noise_px:
            b = Box.from_center(
                (b.cx_px + rng.normal(0, noise_px), b.cy_px + rng.normal(0, noise_px), 30, 20)
            )
        if i % 2 == 0:  # the tracker sees every other frame
            assert est.observe(i, b)
    return est


def test_ground_fix_finds_the_target_where_it_is():
    h = header(0, (5.0, -3.0, -20.0), 40.0, -35.0, 25.0)
    fix = ground_fix(box_of((20.0, 18.0), h), h)
    assert fix is not None
    assert fix.north_m == pytest.approx(20.0, abs=1e-6) and fix.east_m == pytest.approx(18.0, abs=1e-6)
    assert fix.range_m == pytest.approx(math.hypot(15.0, 21.0), abs=1e-6)


def test_a_ray_above_the_horizon_is_no_fix():
    h = header(0, (0.0, 0.0, -20.0), 0.0, 10.0, 0.0)
    assert ground_fix(Box.from_center((320, 240, 10, 10)), h) is None


@pytest.mark.parametrize("v_target", [(3.0, -4.0), (-6.0, 1.5)])
def test_the_estimated_ground_velocity_is_the_targets(v_target):
    est = fly(v_target, noise_px=0.5)
    w = est.predict(2.0)
    assert w is not None
    assert w.v_north_m_s == pytest.approx(v_target[0], abs=0.4)
    assert w.v_east_m_s == pytest.approx(v_target[1], abs=0.4)
    assert w.north_m == pytest.approx(20.0 + v_target[0] * 2.0, abs=0.5)
    assert w.east_m == pytest.approx(18.0 + v_target[1] * 2.0, abs=0.5)


def test_an_old_estimate_is_not_extrapolated():
    est = fly((3.0, 0.0), seconds=0.5)
    assert est.predict(0.5) is not None
    assert est.predict(0.5 + est.config.max_gap_s + 0.1) is None
    est.reset()
    assert est.predict(0.5) is None


def test_the_follower_feeds_the_whole_ground_velocity_forward_in_the_body_frame():
    """A target 20 m ahead (at the standoff) driving east while the vehicle faces north: the
    world feed-forward asks for 5 m/s to the right; the range-rate one cannot see it (0)."""
    est = TargetEstimate(20.0, 0.0, "depression")
    world = VehicleFollower(FollowConfig(standoff_m=20.0, feed_forward="world"))
    sp = world.update(est, 1.0, (0.0, 0.0), 0.0, (0.0, 5.0))
    assert sp.forward_m_s == pytest.approx(0.0, abs=1e-9) and sp.right_m_s == pytest.approx(5.0)
    # facing east the same target velocity is straight ahead
    sp = world.update(est, 1.1, (0.0, 0.0), math.pi / 2, (0.0, 5.0))
    assert sp.forward_m_s == pytest.approx(5.0) and sp.right_m_s == pytest.approx(0.0, abs=1e-9)
    los = VehicleFollower(FollowConfig(standoff_m=20.0))
    sp = los.update(est, 1.0, (0.0, 0.0), 0.0, (0.0, 5.0))
    assert sp.right_m_s == pytest.approx(0.0, abs=1e-9)


class _Vehicle:
    """The link as the policy sees it: telemetry and what was sent."""

    def __init__(self, h: FrameHeader) -> None:
        self.state = VehicleState(
            north_m=h.vehicle_north_m,
            east_m=h.vehicle_east_m,
            down_m=h.vehicle_down_m,
            vn_m_s=0.0,
            ve_m_s=0.0,
            roll_deg=0.0,
            pitch_deg=0.0,
            yaw_deg=h.vehicle_yaw_deg,
        )
        self.gimbal: list = []

    def send_velocity(self, sp, now_s):
        pass

    def send_gimbal(self, sp, now_s):
        self.gimbal.append(sp)

    def take_gimbal_control(self, now_s):
        pass

    def engage(self, now_s):
        pass


class _Pipeline:
    """Coasting with a held box at the image centre (``none`` after the tracker lost the target)."""

    stabilised = False
    reacquire = None
    searching = False

    def predict_at(self, t_s):
        return Prediction(0.0, Box.from_center((320.0, 240.0, 30.0, 20.0)), PredictionSource.TRACKER, 0)


class _Supervisor:
    following = True

    def __init__(self) -> None:
        self.state = TrackState.COASTING


@pytest.mark.parametrize("coast_slew", [False, True])
def test_while_coasting_the_gimbal_slews_towards_the_world_targets_predicted_bearing(coast_slew):
    """The target drove east (to the camera's right) at 6 m/s; the tracker is coasting on a box at
    the image centre. Holding, the gimbal does not turn; slewing, it turns right, onto where the
    world estimate says the target is by now."""
    cfg = CompanionConfig()
    cfg.control.gimbal.coast_slew = coast_slew
    vehicle_ne = (0.0, 0.0, -20.0)
    headers = [header(i, vehicle_ne, 0.0, -40.0, 0.0) for i in range(30)]
    h_last = headers[-1]
    veh = _Vehicle(h_last)
    policy = SetpointPolicy(cfg, veh, _Pipeline(), _Supervisor(), CompanionStats(), lambda s: None)
    frames = [Frame(h.frame_index, h.t_capture_s, np.zeros((480, 640, 3), np.uint8), h) for h in headers]
    obs = [
        Observation(i, i / FPS, i / FPS, i / FPS, TrackerOutput(box_of((23.8, 6.0 * i / FPS), h), 1.0), True)
        for i, h in enumerate(headers[:20])  # seen until frame 19, then the tracker lost it
    ]
    policy.observe(frames, obs)
    policy.control(1.0, True, frames[-1])
    sp = veh.gimbal[-1]
    if coast_slew:
        assert policy.stats.coast_slews == 1
        assert sp.yaw_rate_rad_s > 0.1  # right, towards the east
    else:
        assert policy.stats.coast_slews == 0 and sp.yaw_rate_rad_s == pytest.approx(0.0, abs=1e-9)
        # nothing reads the world estimate (feed-forward range-rate, no slew): it is not kept
        assert policy.target.fixes == 0
