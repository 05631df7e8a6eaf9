"""The stabilised view: a world direction written as pixels of a fixed reference view.

The companion's ego-motion compensation (``companion.egomotion``) writes each tracker box's ray,
rotated into the world (NED) frame with the camera attitude of its exposure, in this frame; the
flight-log training source (:mod:`pvtpp.train.flight_logs`) writes the ray from the vehicle to the
target the same way, so P_M is trained on what it sees in flight::

    az, el = azimuth (from north) and elevation of the ray
    u = cx + fx * max(cos(el_0), 0.1) * wrap(az - az_0)
    v = cy - fy * (el - el_0)

``(az_0, el_0)`` is the reference direction (the optical axis when tracking started). Near it one
stabilised pixel is one image pixel; azimuth wraps, so the frame stays defined all around
(:meth:`StableView.to_px_continuous`, the companion's, unwraps it instead along a track).
"""

from __future__ import annotations

import math

__all__ = ["MIN_COS_EL", "StableView", "direction_angles", "wrap_angle"]

#: azimuth is ill-conditioned straight down: below this cosine of the reference elevation the
#: horizontal scale is held (a reference view at -84 deg or steeper)
MIN_COS_EL = 0.1


def wrap_angle(a: float) -> float:
    """``a`` wrapped to [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def direction_angles(north: float, east: float, down: float) -> tuple[float, float]:
    """(azimuth from north, elevation; radians, up positive) of a direction in NED components."""
    return math.atan2(east, north), math.atan2(-down, math.hypot(north, east))


class StableView:
    """The pixel frame of the reference direction ``(az0_rad, el0_rad)`` through a pinhole of
    focal lengths ``fx_px`` / ``fy_px`` and principal point ``cx_px`` / ``cy_px``."""

    __slots__ = ("_last_daz_rad", "az0_rad", "cx_px", "cy_px", "el0_rad", "fx_px", "fy_px", "s_az_px")

    def __init__(
        self, fx_px: float, fy_px: float, cx_px: float, cy_px: float, az0_rad: float, el0_rad: float
    ) -> None:
        if not (fx_px > 0 and fy_px > 0):
            raise ValueError(f"StableView: focal lengths must be > 0, got {fx_px}, {fy_px}")
        self.fx_px, self.fy_px, self.cx_px, self.cy_px = fx_px, fy_px, cx_px, cy_px
        self.az0_rad, self.el0_rad = az0_rad, el0_rad
        #: pixels per radian of azimuth
        self.s_az_px = fx_px * max(math.cos(el0_rad), MIN_COS_EL)
        self._last_daz_rad: float | None = None  # to_px_continuous's last azimuth offset

    def _px(self, daz_rad: float, el_rad: float) -> tuple[float, float]:
        """The stabilised pixel of azimuth offset ``daz_rad`` from the reference and elevation ``el_rad``."""
        return self.cx_px + self.s_az_px * daz_rad, self.cy_px - self.fy_px * (el_rad - self.el0_rad)

    def to_px(self, az_rad: float, el_rad: float) -> tuple[float, float]:
        """The stabilised pixel ``(u, v)`` of a direction."""
        return self._px(wrap_angle(az_rad - self.az0_rad), el_rad)

    def to_px_continuous(self, az_rad: float, el_rad: float) -> tuple[float, float]:
        """:meth:`to_px` with the azimuth offset taken on the turn nearest the last call's, so that
        a target followed round a loop (past half a turn from the reference) moves on in ``u``
        instead of jumping a full turn (2 pi s_az px); :meth:`to_angles` maps it back, azimuth
        being periodic. The same as :meth:`to_px` while the offset stays within half a turn."""
        d = wrap_angle(az_rad - self.az0_rad)
        if self._last_daz_rad is not None:
            d += 2 * math.pi * round((self._last_daz_rad - d) / (2 * math.pi))
        self._last_daz_rad = d
        return self._px(d, el_rad)

    def to_angles(self, u_px: float, v_px: float) -> tuple[float, float]:
        """The direction ``(az, el)`` of a stabilised pixel (elevation not clamped)."""
        return self.az0_rad + (u_px - self.cx_px) / self.s_az_px, self.el0_rad - (
            v_px - self.cy_px
        ) / self.fy_px
