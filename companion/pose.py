"""Where the camera and the vehicle are now, as the companion knows it.

The newest frame's header (the attitude and position at its exposure) comes first where it has
one; telemetry (:class:`~companion.vehicle.base.VehicleState`) fills in otherwise. Pure functions
of a frame and a vehicle state.
"""

from __future__ import annotations

import math

from companion.control import GimbalState
from companion.safety import VehicleKinematics, all_finite
from companion.sources.base import Frame
from companion.vehicle.base import VehicleState
from companion.wire import CameraIntrinsics

__all__ = ["camera_intrinsics", "gimbal_state", "vehicle_kinematics"]


def camera_intrinsics(frame: Frame | None, hfov_deg: float) -> CameraIntrinsics | None:
    """The frame's own intrinsics, else a pinhole of ``hfov_deg`` over its size (None: no frame)."""
    if frame is None:
        return None
    if frame.intrinsics is not None:
        return frame.intrinsics
    return CameraIntrinsics.from_hfov(frame.width_px, frame.height_px, hfov_deg)


def gimbal_state(frame: Frame | None, st: VehicleState) -> GimbalState:
    """The gimbal's body-relative angles: the frame header's, else telemetry's, else level ahead."""
    if frame is not None and frame.header is not None:
        return GimbalState(frame.header.gimbal_pitch_deg, frame.header.gimbal_yaw_deg)
    if math.isfinite(st.gimbal_pitch_deg) and math.isfinite(st.gimbal_yaw_deg):
        return GimbalState(st.gimbal_pitch_deg, st.gimbal_yaw_deg)
    return GimbalState(0.0, 0.0)


def vehicle_kinematics(st: VehicleState, frame: Frame | None) -> VehicleKinematics | None:
    """The vehicle's local position and yaw: telemetry's, else the frame header's (None: neither)."""
    if all_finite((st.north_m, st.east_m, st.down_m, st.yaw_deg)):
        return VehicleKinematics(st.north_m, st.east_m, st.down_m, math.radians(st.yaw_deg))
    if frame is not None and frame.header is not None:
        h = frame.header
        return VehicleKinematics(
            h.vehicle_north_m, h.vehicle_east_m, h.vehicle_down_m, math.radians(h.vehicle_yaw_deg)
        )
    return None
