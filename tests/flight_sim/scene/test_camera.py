import math

import numpy as np
import pytest

from companion.wire import CameraIntrinsics
from flight_sim.scene.camera import (
    CameraPose,
    camera_pose_from_gimbal,
    euler_from_matrix,
    ground_homography,
    look_at,
    project_points,
    rotation_matrix,
)

INTR = CameraIntrinsics.from_hfov(640, 480, 80.0)
F = 320.0 / math.tan(math.radians(40.0))


def test_intrinsics_from_default_fov():
    assert INTR.fx_px == pytest.approx(381.37, abs=0.01)
    assert (INTR.cx_px, INTR.cy_px) == (320.0, 240.0)


def test_level_camera_looking_north_projects_east_right_down_down():
    pose = CameraPose(0.0, 0.0, -10.0, 0.0, 0.0, 0.0)
    uv, ok = project_points(pose, INTR, np.array([[20.0, 0.0, -10.0], [20.0, 2.0, -10.0], [20.0, 0.0, -8.0]]))
    assert ok.all()
    np.testing.assert_allclose(uv[0], [320.0, 240.0])
    np.testing.assert_allclose(uv[1], [320.0 + F * 2 / 20, 240.0])  # east is right
    np.testing.assert_allclose(uv[2], [320.0, 240.0 + F * 2 / 20])  # lower is down


def test_nadir_camera_north_is_up():
    pose = CameraPose(0.0, 0.0, -25.0, 0.0, -90.0, 0.0)
    uv, _ = project_points(pose, INTR, np.array([[5.0, 0.0, 0.0], [0.0, 5.0, 0.0]]))
    np.testing.assert_allclose(uv[0], [320.0, 240.0 - F * 5 / 25], atol=1e-9)
    np.testing.assert_allclose(uv[1], [320.0 + F * 5 / 25, 240.0], atol=1e-9)


def test_points_behind_the_camera_are_not_projected():
    pose = CameraPose(0.0, 0.0, -10.0, 0.0, 0.0, 90.0)  # looking east
    uv, ok = project_points(pose, INTR, np.array([[0.0, -5.0, -10.0], [0.0, 5.0, -10.0]]))
    assert list(ok) == [False, True]
    assert np.isnan(uv[0]).all()


def test_look_at_puts_the_target_at_the_principal_point():
    rng = np.random.default_rng(3)
    for _ in range(20):
        cam = rng.uniform(-50, 50, 3) + np.array([0, 0, -60])
        tgt = rng.uniform(-50, 50, 3) * np.array([1, 1, 0])
        pose = look_at(cam, tgt)
        uv, ok = project_points(pose, INTR, tgt[None])
        assert ok[0]
        np.testing.assert_allclose(uv[0], [320.0, 240.0], atol=1e-6)
        assert pose.pitch_deg < 0


def test_ground_homography_agrees_with_projection():
    pose = CameraPose(-20.0, 3.0, -25.0, 2.0, -50.0, 10.0)
    h = ground_homography(pose, INTR)
    pts = np.array([[0.0, 0.0], [5.0, -3.0], [12.0, 4.0]])
    uv, _ = project_points(pose, INTR, np.column_stack([pts, np.zeros(3)]))
    q = (h @ np.column_stack([pts, np.ones(3)]).T).T
    np.testing.assert_allclose(q[:, :2] / q[:, 2:], uv, atol=1e-9)


def test_euler_round_trip():
    for rpy in ((10.0, -30.0, 120.0), (-5.0, 60.0, -170.0), (0.0, -89.0, 45.0)):
        np.testing.assert_allclose(euler_from_matrix(rotation_matrix(*rpy)), rpy, atol=1e-9)


def test_gimbal_pose_stabilised_and_composed():
    st = camera_pose_from_gimbal((1.0, 2.0, -25.0), 5.0, -3.0, 30.0, 0.0, -45.0, 20.0)
    assert (st.yaw_deg, st.pitch_deg, st.roll_deg) == pytest.approx((50.0, -45.0, 0.0))
    level = camera_pose_from_gimbal((1.0, 2.0, -25.0), 0.0, 0.0, 30.0, 0.0, -45.0, 20.0, stabilised=False)
    assert (level.yaw_deg, level.pitch_deg) == pytest.approx((50.0, -45.0))
    tilted = camera_pose_from_gimbal((0.0, 0.0, -25.0), 0.0, 10.0, 0.0, 0.0, -45.0, 0.0, stabilised=False)
    assert tilted.pitch_deg == pytest.approx(-35.0)  # nose-up vehicle lifts a body-fixed camera
    off = camera_pose_from_gimbal(
        (0.0, 0.0, -25.0), 0.0, 0.0, 90.0, 0.0, -90.0, 0.0, offset_body_m=(0.2, 0, 0.1)
    )
    assert (off.north_m, off.east_m, off.down_m) == pytest.approx((0.0, 0.2, -24.9))


def test_pose_rejects_nan():
    with pytest.raises(ValueError, match="pitch_deg"):
        CameraPose(0.0, 0.0, -10.0, 0.0, float("nan"), 0.0)
