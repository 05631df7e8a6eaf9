"""Pinhole camera geometry in the local NED earth frame.

A :class:`CameraPose` gives the camera's optical centre (``north_m``, ``east_m``, ``down_m``) and its
orientation as aerospace Z-Y-X Euler angles of the *optical axis*: ``yaw_deg`` 0 looks north and 90
looks east, ``pitch_deg`` negative looks down (-90 is straight down), ``roll_deg`` turns the image
clockwise about the optical axis. With all angles 0 the camera looks north, image right is east and
image down is earth down.

Camera coordinates are OpenCV's: x right, y down, z along the optical axis. A world point ``p`` maps to
``p_cam = M @ (p - c)`` with ``M = B @ R.T`` (``R`` the body-to-NED rotation of the Euler angles, ``B``
the fixed permutation body (forward, right, down) -> optical (right, down, forward)), then to pixels with
the intrinsics ``K``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from companion.wire import CameraIntrinsics

__all__ = [
    "NEAR_PLANE_M",
    "CameraPose",
    "camera_matrix",
    "camera_pose_from_gimbal",
    "camera_to_pixels",
    "euler_from_matrix",
    "ground_homography",
    "look_at",
    "project_points",
    "rotation_matrix",
    "world_to_camera",
]

#: points closer than this along the optical axis are clipped (not projected)
NEAR_PLANE_M = 0.25

# body (forward, right, down) -> optical (right, down, forward)
_BODY_TO_OPTICAL = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def rotation_matrix(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """Body-to-NED rotation ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (aerospace Z-Y-X)."""
    r, p, y = (math.radians(a) for a in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def euler_from_matrix(rot: np.ndarray) -> tuple[float, float, float]:
    """(roll_deg, pitch_deg, yaw_deg) of a body-to-NED rotation matrix (inverse of :func:`rotation_matrix`)."""
    pitch = math.asin(max(-1.0, min(1.0, -float(rot[2, 0]))))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(float(rot[2, 1]), float(rot[2, 2]))
        yaw = math.atan2(float(rot[1, 0]), float(rot[0, 0]))
    else:  # gimbal lock: put everything into yaw
        roll = 0.0
        yaw = math.atan2(-float(rot[0, 1]), float(rot[1, 1]))
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


@dataclass(frozen=True)
class CameraPose:
    """Where the camera is and where its optical axis points, in the local NED frame."""

    north_m: float
    east_m: float
    down_m: float
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("north_m", "east_m", "down_m", "roll_deg", "pitch_deg", "yaw_deg"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"CameraPose.{name} must be a finite number, got {v!r}")

    @functools.cached_property
    def position_ned_m(self) -> np.ndarray:
        """The optical centre (read-only, computed once per pose)."""
        c = np.array([self.north_m, self.east_m, self.down_m], dtype=np.float64)
        c.flags.writeable = False
        return c

    @property
    def rotation(self) -> np.ndarray:
        """Body-to-NED rotation of the optical frame (x forward along the optical axis)."""
        return rotation_matrix(self.roll_deg, self.pitch_deg, self.yaw_deg)

    @functools.cached_property
    def world_to_optical(self) -> np.ndarray:
        """3x3 ``M`` with ``p_cam = M @ (p_ned - c)`` in OpenCV optical axes (computed once per pose, read-only)."""
        m = _BODY_TO_OPTICAL @ self.rotation.T
        m.flags.writeable = False
        return m

    @functools.cached_property
    def _homographies(self) -> dict:
        """:func:`ground_homography`'s memo for this pose object."""
        return {}

    @property
    def forward_ned(self) -> np.ndarray:
        return self.rotation[:, 0].copy()


def camera_matrix(intr: CameraIntrinsics) -> np.ndarray:
    return np.array([[intr.fx_px, 0.0, intr.cx_px], [0.0, intr.fy_px, intr.cy_px], [0.0, 0.0, 1.0]])


def world_to_camera(pose: CameraPose, points_ned_m: np.ndarray) -> np.ndarray:
    """Nx3 NED points -> Nx3 OpenCV camera coordinates (z = depth along the optical axis)."""
    pts = np.asarray(points_ned_m, dtype=np.float64).reshape(-1, 3)
    return (pts - pose.position_ned_m) @ pose.world_to_optical.T


def camera_to_pixels(cam_pts: np.ndarray, intr: CameraIntrinsics) -> np.ndarray:
    """The pinhole projection: (..., 3) OpenCV camera coordinates (z > 0) -> (..., 2) pixels."""
    z = cam_pts[..., 2]
    return np.stack(
        [intr.fx_px * cam_pts[..., 0] / z + intr.cx_px, intr.fy_px * cam_pts[..., 1] / z + intr.cy_px],
        axis=-1,
    )


def project_points(
    pose: CameraPose, intr: CameraIntrinsics, points_ned_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Project Nx3 NED points to Nx2 pixels; also returns the mask of points in front of the near plane.

    Pixels of points behind the near plane are NaN.
    """
    cam = world_to_camera(pose, points_ned_m)
    in_front = cam[:, 2] > NEAR_PLANE_M
    uv = np.full((cam.shape[0], 2), np.nan)
    uv[in_front] = camera_to_pixels(cam[in_front], intr)
    return uv, in_front


def ground_homography(pose: CameraPose, intr: CameraIntrinsics, ground_down_m: float = 0.0) -> np.ndarray:
    """3x3 homography from ground-plane coordinates ``(north_m, east_m, 1)`` to image pixels.

    Read-only and kept on the pose object (a frame's ground pass and its motion blur ask for the same
    pose's); an equal pose built anew computes it again, so a cached value is always this pose's own.
    """
    memo = pose._homographies
    key = (intr, ground_down_m)
    h = memo.get(key)
    if h is None:
        h = _ground_homography(pose, intr, ground_down_m)
        h.flags.writeable = False
        memo[key] = h
    return h


def _ground_homography(pose: CameraPose, intr: CameraIntrinsics, ground_down_m: float) -> np.ndarray:
    m = pose.world_to_optical
    c = pose.position_ned_m
    # p_cam = M @ ([n, e, d0] - c) = M[:, 0] n + M[:, 1] e + M @ ([0, 0, d0] - c)
    t = m @ (np.array([0.0, 0.0, ground_down_m]) - c)
    return camera_matrix(intr) @ np.column_stack([m[:, 0], m[:, 1], t])


def look_at(
    position_ned_m: tuple[float, float, float] | np.ndarray,
    target_ned_m: tuple[float, float, float] | np.ndarray,
    roll_deg: float = 0.0,
) -> CameraPose:
    """A pose at ``position_ned_m`` whose optical axis passes through ``target_ned_m``."""
    c = np.asarray(position_ned_m, dtype=np.float64)
    d = np.asarray(target_ned_m, dtype=np.float64) - c
    horiz = math.hypot(d[0], d[1])
    if horiz < 1e-9 and abs(d[2]) < 1e-9:
        raise ValueError("look_at: the camera and the target are at the same point")
    yaw = math.degrees(math.atan2(d[1], d[0])) if horiz > 1e-9 else 0.0
    pitch = math.degrees(math.atan2(-d[2], horiz))
    return CameraPose(float(c[0]), float(c[1]), float(c[2]), roll_deg, pitch, yaw)


def camera_pose_from_gimbal(
    vehicle_ned_m: tuple[float, float, float],
    vehicle_roll_deg: float,
    vehicle_pitch_deg: float,
    vehicle_yaw_deg: float,
    gimbal_roll_deg: float,
    gimbal_pitch_deg: float,
    gimbal_yaw_deg: float,
    stabilised: bool = True,
    offset_body_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> CameraPose:
    """The camera pose of a gimbal camera whose angles are given relative to the vehicle body.

    ``stabilised=True`` models a 3-axis stabilised gimbal (roll and pitch held to the horizon, yaw relative to
    the vehicle heading): the optical axis is yaw ``vehicle_yaw + gimbal_yaw``, pitch ``gimbal_pitch``, roll
    ``gimbal_roll``. Otherwise the gimbal rotation is composed with the full vehicle attitude.
    ``offset_body_m`` is the camera's mount point in the vehicle body frame (forward, right, down).
    """
    r_body = rotation_matrix(vehicle_roll_deg, vehicle_pitch_deg, vehicle_yaw_deg)
    pos = np.asarray(vehicle_ned_m, dtype=np.float64) + r_body @ np.asarray(offset_body_m, dtype=np.float64)
    if stabilised:
        roll, pitch, yaw = gimbal_roll_deg, gimbal_pitch_deg, vehicle_yaw_deg + gimbal_yaw_deg
    else:
        roll, pitch, yaw = euler_from_matrix(
            r_body @ rotation_matrix(gimbal_roll_deg, gimbal_pitch_deg, gimbal_yaw_deg)
        )
    yaw = (yaw + 180.0) % 360.0 - 180.0
    return CameraPose(float(pos[0]), float(pos[1]), float(pos[2]), float(roll), float(pitch), float(yaw))
