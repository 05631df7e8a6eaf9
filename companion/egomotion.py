"""Ego-motion compensation: boxes in a camera-rotation-free ("stabilised") image frame.

In a closed loop the gimbal and the vehicle turn to keep the target centred, so most of a box's
motion in the image is the camera's own rotation. A motion predictor fed raw boxes extrapolates
that rotation too (and overshoots when the gimbal stops). :class:`EgoMotion` maps a box centre to
world angles with the camera attitude at its frame's exposure (gimbal angles relative to the body
plus the vehicle's yaw and pitch, from the frame header; roll is ignored) and back to pixels in an
equidistant frame anchored at the attitude when tracking started::

    u' = cx + fx * (yaw_cam + atan((u - cx) / fx) - yaw_0)
    v' = cy - fy * (pitch_cam - atan((v - cy) / fy) - pitch_0)

Sizes are left as they are. :meth:`to_image` inverts the map for the camera attitude at the time
of use (the newest frame's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.wire import FrameHeader
from pvtpp.types import Box


@dataclass(frozen=True)
class CameraPose:
    yaw_rad: float  # world (NED) yaw of the optical axis
    pitch_rad: float  # elevation of the optical axis (negative = down)

    @classmethod
    def from_header(cls, h: FrameHeader) -> CameraPose | None:
        yaw = math.radians(h.vehicle_yaw_deg + h.gimbal_yaw_deg)
        pitch = math.radians(h.vehicle_pitch_deg + h.gimbal_pitch_deg)
        if not (math.isfinite(yaw) and math.isfinite(pitch)):
            return None
        return cls(yaw, pitch)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class EgoMotion:
    def __init__(self, header: FrameHeader) -> None:
        pose = CameraPose.from_header(header)
        if pose is None:
            raise ValueError(f"frame {header.frame_index}: camera attitude is not finite")
        self.ref = pose
        self.fx, self.fy, self.cx, self.cy = header.fx_px, header.fy_px, header.cx_px, header.cy_px
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"frame {header.frame_index}: focal lengths must be > 0")

    def to_stable(self, box: Box, pose: CameraPose) -> Box:
        yaw = pose.yaw_rad + math.atan((box.cx_px - self.cx) / self.fx)
        pitch = pose.pitch_rad - math.atan((box.cy_px - self.cy) / self.fy)
        u = self.cx + self.fx * _wrap(yaw - self.ref.yaw_rad)
        v = self.cy - self.fy * (pitch - self.ref.pitch_rad)
        return Box.from_center((u, v, box.w_px, box.h_px))

    def to_image(self, box: Box, pose: CameraPose) -> Box:
        yaw = self.ref.yaw_rad + (box.cx_px - self.cx) / self.fx
        pitch = self.ref.pitch_rad - (box.cy_px - self.cy) / self.fy
        a_y = _wrap(yaw - pose.yaw_rad)
        a_p = pitch - pose.pitch_rad
        lim = math.radians(89.0)
        a_y, a_p = max(-lim, min(lim, a_y)), max(-lim, min(lim, a_p))
        u = self.cx + self.fx * math.tan(a_y)
        v = self.cy - self.fy * math.tan(a_p)
        return Box.from_center((u, v, box.w_px, box.h_px))
