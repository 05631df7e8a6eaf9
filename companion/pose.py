"""Where the camera and the vehicle are now, as the companion knows it.

The newest frame's header (the attitude and position at its exposure) comes first where it has
one; telemetry (:class:`~companion.vehicle.base.VehicleState`) fills in otherwise. A frame from a
real camera has no header: :func:`with_attitude` gives it one built from the telemetry buffered
around its capture time (:class:`~companion.attitude.TelemetryAttitude`), so everything that reads
a header's attitude (ego-motion compensation, the target's ground state, these functions) reads
that one. Pure functions of a frame and a vehicle state (and the telemetry buffer).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from companion.attitude import TelemetryAttitude
from companion.control import GimbalState
from companion.safety import VehicleKinematics, all_finite
from companion.sources.base import Frame
from companion.vehicle.base import VehicleState
from companion.wire import CameraIntrinsics

__all__ = ["AttitudeSource", "camera_intrinsics", "gimbal_state", "vehicle_kinematics", "with_attitude"]

#: where a frame's camera attitude came from: its own header, telemetry, or nowhere (no header and
#: no recent telemetry: the frame is used without attitude, as before)
AttitudeSource = Literal["header", "telemetry", "none"]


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


def with_attitude(
    frame: Frame, mode: str, telemetry: TelemetryAttitude | None, hfov_deg: float
) -> tuple[Frame, AttitudeSource]:
    """``frame`` with the camera attitude ``mode`` asks for (``camera.attitude``: auto / header /
    telemetry), and where it came from. A header built from telemetry keeps the frame's own
    intrinsics (else a pinhole of ``hfov_deg``) and its index and stamp; ``telemetry`` None: none
    is buffered (the frame keeps what it has)."""
    if mode == "header" or (mode == "auto" and frame.header is not None) or telemetry is None:
        return frame, ("header" if frame.header is not None else "none")
    intr = camera_intrinsics(frame, hfov_deg)
    assert intr is not None
    built = telemetry.header_for(frame.frame_index, frame.t_capture_s, intr)
    if built is None:  # no telemetry recent enough: the frame keeps what it has
        return frame, ("header" if frame.header is not None else "none")
    if frame.header is not None:  # the sender's encoding, payload length and stamp stay
        built = dataclasses.replace(
            built,
            t_capture_ns=frame.header.t_capture_ns,
            encoding=frame.header.encoding,
            payload_len=frame.header.payload_len,
        )
    return dataclasses.replace(frame, header=built), "telemetry"
