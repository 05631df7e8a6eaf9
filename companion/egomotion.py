"""Ego-motion compensation: boxes in a camera-rotation-free ("stabilised") image frame.

In a closed loop the gimbal and the vehicle turn to keep the target centred, and an imperfect
gimbal shakes, so much of a box's motion in the image is the camera's own rotation. A motion
predictor fed raw boxes extrapolates that rotation too (and overshoots when the gimbal stops).
:class:`EgoMotion` maps a box centre to the *world direction* of its ray, with the camera attitude
at its frame's exposure (from the frame header: vehicle yaw/pitch/roll plus the body-relative
gimbal angles), and writes that direction as pixels of a fixed reference view, the attitude when
tracking started::

    ray_world = R(pose) @ (1, (u - cx) / fx, (v - cy) / fy)        (body axes: forward, right, down)
    az, el    = azimuth and elevation of ray_world
    u' = cx + fx * cos(el_0) * wrap(az - az_0)
    v' = cy - fy * (el - el_0)

``R`` is the aerospace Z-Y-X rotation (yaw, pitch, roll) of the optical axis. Near the reference
direction one stabilised pixel is one image pixel (the ``cos(el_0)`` factor: a camera looking down
at ``el_0`` sees a turn in azimuth shortened by it), far from it the frame stays well defined
(azimuth wraps; it is not a projection that fails behind the camera). Sizes are left as they
are. :meth:`to_image` inverts the map exactly for the camera attitude of the time of use (the
newest frame's). Rotation only: the vehicle's translation is part of the target's apparent motion,
which is what the predictor extrapolates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.wire import FrameHeader
from pvtpp.stable_view import StableView, direction_angles
from pvtpp.types import Box

__all__ = ["CameraPose", "EgoMotion"]

# forward component below which a direction counts as behind the camera
_MIN_FORWARD = 1e-3
#: a direction far off the optical axis, or behind the camera, is drawn at most this many image
#: half-diagonals from the principal point, on its side: far outside the image all the same (the
#: controller saturates long before), but bounded, where ``f · right / 1e-3`` put a forecast that
#: went behind the camera some 10^5 px away and made a flight's mean CLE meaningless
MAX_OFFSET_HALF_DIAGONALS = 4.0


@dataclass(frozen=True)
class CameraPose:
    """World (NED) attitude of the optical axis: yaw from north, pitch (elevation, negative = down),
    roll about the axis."""

    yaw_rad: float
    pitch_rad: float
    roll_rad: float = 0.0

    @classmethod
    def from_header(cls, h: FrameHeader) -> CameraPose | None:
        yaw = math.radians(h.vehicle_yaw_deg + h.gimbal_yaw_deg)
        pitch = math.radians(h.vehicle_pitch_deg + h.gimbal_pitch_deg)
        roll = math.radians(h.vehicle_roll_deg + h.gimbal_roll_deg)
        if not (math.isfinite(yaw) and math.isfinite(pitch) and math.isfinite(roll)):
            return None
        return cls(yaw, pitch, roll)

    def matrix(self) -> tuple[tuple[float, float, float], ...]:
        """Body-to-NED rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` as rows."""
        cr, sr = math.cos(self.roll_rad), math.sin(self.roll_rad)
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        cy, sy = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return (
            (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            (-sp, cp * sr, cp * cr),
        )


class EgoMotion:
    def __init__(self, header: FrameHeader) -> None:
        pose = CameraPose.from_header(header)
        if pose is None:
            raise ValueError(f"frame {header.frame_index}: camera attitude is not finite")
        self.fx, self.fy, self.cx, self.cy = header.fx_px, header.fy_px, header.cx_px, header.cy_px
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"frame {header.frame_index}: focal lengths must be > 0")
        self.ref = pose
        # the reference direction is the optical axis at the start
        self.view = StableView(self.fx, self.fy, self.cx, self.cy, *self._direction(self.cx, self.cy, pose))

    def _direction(self, u: float, v: float, pose: CameraPose) -> tuple[float, float]:
        d = (1.0, (u - self.cx) / self.fx, (v - self.cy) / self.fy)
        r = pose.matrix()
        n, e, dn = (r[i][0] * d[0] + r[i][1] * d[1] + r[i][2] * d[2] for i in range(3))
        return direction_angles(n, e, dn)

    def to_stable(self, box: Box, pose: CameraPose) -> Box:
        # continuous along the track: a loop takes the target past half a turn from the reference
        u, v = self.view.to_px_continuous(*self._direction(box.cx_px, box.cy_px, pose))
        return Box.from_center((u, v, box.w_px, box.h_px))

    def to_image(self, box: Box, pose: CameraPose) -> Box:
        az, el = self.view.to_angles(box.cx_px, box.cy_px)
        el = max(-math.pi / 2, min(math.pi / 2, el))
        w = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el))
        r = pose.matrix()
        # body = R^T w
        fwd, right, down = (r[0][j] * w[0] + r[1][j] * w[1] + r[2][j] * w[2] for j in range(3))
        behind = fwd < _MIN_FORWARD
        if behind:
            # behind the camera: put it far outside the image on the side it lies, never at a
            # mirrored position inside it
            fwd = _MIN_FORWARD
        du, dv = self.fx * right / fwd, self.fy * down / fwd
        r = math.hypot(du, dv)
        r_max = MAX_OFFSET_HALF_DIAGONALS * math.hypot(self.cx, self.cy)
        if behind and r == 0.0:  # straight behind: no side to take, any one is as far
            du, r = r_max, r_max
        if r > r_max:
            du, dv = du * r_max / r, dv * r_max / r
        return Box.from_center((self.cx + du, self.cy + dv, box.w_px, box.h_px))
