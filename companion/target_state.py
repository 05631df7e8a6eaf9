"""The target's state on the ground, in the local NED frame: position and velocity, filtered.

Each valid tracker box becomes a ground point: the ray through the box centre, with the camera's
world attitude at that frame's exposure (vehicle yaw / pitch / roll plus the body-relative gimbal
angles, :class:`companion.egomotion.CameraPose`) and the vehicle's position then, meets the flat
ground (``down = 0``, the plane the follower's depression range assumes too)::

    ray  = R(pose) @ (1, (u - cx) / fx, (v - cy) / fy)        (forward, right, down)
    p    = vehicle + ray * (-vehicle_down / ray_down)          (ray_down > 0: it points below the horizon)

A ray that meets the ground further than ``max_range_m`` away (or not at all) is no measurement.
A constant-velocity Kalman filter in world coordinates (state ``north, east, v_north, v_east``;
white-acceleration process noise ``accel_noise_m_s2``; a position noise that grows with range,
``position_noise_m + angle_noise_rad * range * range / height``: one angle error on a grazing
ray moves the ground point by that much) smooths the points; a gap longer than ``max_gap_s``
starts it afresh. :meth:`TargetTracker.predict` extrapolates the state to any later time, in
clock seconds (the times of the frames' exposures). Nothing here reads a clock.

Through a gap (the target hidden, a search after LOST), :meth:`TargetTracker.predict_through_gap`
extrapolates the last state for at most ``coast_horizon_s`` after the last fix and holds that
position afterwards (velocity 0: a car that went under a tree is looked for where it would be after
that long, not driven on forever). :meth:`TargetTracker.expected_side_px` is the target's size in
pixels as seen from a camera at a given distance, from the median of ``side x distance`` over the
last ``size_fixes`` fixes (a box that grew over a hidden target at the end of a track moves it little).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

from companion.egomotion import CameraPose
from companion.wire import FrameHeader
from pvtpp.fieldchecks import require_integer, require_non_negative, require_positive
from pvtpp.types import Box

__all__ = ["GroundFix", "TargetStateConfig", "TargetTracker", "WorldTarget", "ground_fix", "project_to_image"]

# a ray must point at least this far below the horizon (its down component) to meet the ground
_MIN_RAY_DOWN = 1e-3


@dataclass
class TargetStateConfig:
    """``control.target_state``: the world-frame target estimator (see the module docstring)."""

    accel_noise_m_s2: float = 4.0  # std of the target's white acceleration (turns, braking)
    position_noise_m: float = 0.5  # std of a ground fix right below a steep ray
    angle_noise_rad: float = 0.01  # std of the ray's direction (box centre jitter, attitude)
    max_range_m: float = 150.0  # a ground fix further away than this is ignored
    max_gap_s: float = 1.5  # a longer gap between fixes restarts the filter
    init_speed_std_m_s: float = 10.0  # std of the velocity of a freshly started filter
    coast_horizon_s: float = 2.0  # through a gap, extrapolate this long after the last fix, then hold
    size_fixes: int = 150  # the target's size from the median of side x distance over these fixes

    def __post_init__(self) -> None:
        require_integer(self, "size_fixes", minimum=1, where="control.target_state")
        require_positive(
            self,
            "coast_horizon_s",
            "accel_noise_m_s2",
            "position_noise_m",
            "max_range_m",
            "max_gap_s",
            "init_speed_std_m_s",
            where="control.target_state",
        )
        require_non_negative(self, "angle_noise_rad", where="control.target_state")


@dataclass(frozen=True)
class GroundFix:
    """Where one box centre's ray meets the ground (local NED, metres) and how far that is."""

    north_m: float
    east_m: float
    range_m: float  # horizontal distance from the vehicle
    height_m: float  # the vehicle's height above the ground


@dataclass(frozen=True)
class WorldTarget:
    """The filtered target at ``t_s`` (clock seconds): position and ground velocity, NED."""

    t_s: float
    north_m: float
    east_m: float
    v_north_m_s: float
    v_east_m_s: float
    fixes: int  # ground fixes since the filter (re)started


def _ray_world(u: float, v: float, h: FrameHeader, pose: CameraPose) -> tuple[float, float, float]:
    d = (1.0, (u - h.cx_px) / h.fx_px, (v - h.cy_px) / h.fy_px)
    r = pose.matrix()
    n, e, dn = (r[i][0] * d[0] + r[i][1] * d[1] + r[i][2] * d[2] for i in range(3))
    return n, e, dn


def ground_fix(box: Box, header: FrameHeader, max_range_m: float = math.inf) -> GroundFix | None:
    """The ground point under ``box``'s centre in the frame of ``header`` (None: the ray does not
    meet the ground within ``max_range_m``, or the header is not usable)."""
    pose = CameraPose.from_header(header)
    height = -header.vehicle_down_m
    if pose is None or not (height > 0 and header.fx_px > 0 and header.fy_px > 0):
        return None
    n, e, dn = _ray_world(box.cx_px, box.cy_px, header, pose)
    if not dn > _MIN_RAY_DOWN * math.sqrt(n * n + e * e + dn * dn):
        return None
    s = height / dn
    dn_m, de_m = n * s, e * s
    rng = math.hypot(dn_m, de_m)
    if not (math.isfinite(rng) and rng <= max_range_m):
        return None
    return GroundFix(header.vehicle_north_m + dn_m, header.vehicle_east_m + de_m, rng, height)


def project_to_image(
    north_m: float,
    east_m: float,
    vehicle_ned_m: tuple[float, float, float],
    pose: CameraPose,
    fx_px: float,
    fy_px: float,
    cx_px: float,
    cy_px: float,
    down_m: float = 0.0,
) -> tuple[float, float] | None:
    """The pixel where the point ``(north, east, down)`` (by default on the ground) appears for a
    camera at ``vehicle_ned_m`` with attitude ``pose`` (None: behind the camera)."""
    w = (north_m - vehicle_ned_m[0], east_m - vehicle_ned_m[1], down_m - vehicle_ned_m[2])
    r = pose.matrix()
    fwd, right, down = (r[0][j] * w[0] + r[1][j] * w[1] + r[2][j] * w[2] for j in range(3))
    if fwd <= 1e-6:
        return None
    return cx_px + fx_px * right / fwd, cy_px + fy_px * down / fwd


class TargetTracker:
    """The constant-velocity Kalman filter of the target's ground position (module docstring).

    :meth:`note_frame` keeps the headers of the recent frames (a box is located with the header of
    the frame it was found in); :meth:`observe` adds one box; :meth:`predict` extrapolates.
    """

    def __init__(self, config: TargetStateConfig | None = None, max_headers: int = 128) -> None:
        self.config = config or TargetStateConfig()
        self._headers: collections.OrderedDict[int, FrameHeader] = collections.OrderedDict()
        self._max_headers = max_headers
        self.reset()

    def reset(self) -> None:
        """Forget the target (a new track)."""
        # the two axes share one covariance (same model, same isotropic noise): (pos, vel) each
        self._n = self._vn = self._e = self._ve = 0.0
        self._p00 = self._p01 = self._p11 = 0.0
        self._t_s: float | None = None
        self.fixes = 0
        self.last_fix: GroundFix | None = None
        self.last_box: Box | None = None
        self._side_m: collections.deque[float] = collections.deque(maxlen=self.config.size_fixes)

    def note_frame(self, header: FrameHeader | None) -> None:
        if header is None:
            return
        self._headers[header.frame_index] = header
        while len(self._headers) > self._max_headers:
            self._headers.popitem(last=False)

    def header(self, frame_index: int) -> FrameHeader | None:
        return self._headers.get(frame_index)

    def observe(self, frame_index: int, box: Box) -> bool:
        """Add the tracker's box of frame ``frame_index`` (True: it gave a ground fix)."""
        h = self._headers.get(frame_index)
        if h is None or not box.is_finite():
            return False
        fix = ground_fix(box, h, self.config.max_range_m)
        if fix is None:
            return False
        self.add_fix(fix, h.t_capture_s)
        # side x distance: the size a box of the target has at 1 m (metres per focal length)
        self._side_m.append(
            math.sqrt(max(box.area_px2, 0.0)) * math.hypot(fix.range_m, fix.height_m) / h.fx_px
        )
        self.last_box = box
        return True

    def add_fix(self, fix: GroundFix, t_s: float) -> None:
        c = self.config
        sigma = c.position_noise_m + c.angle_noise_rad * fix.range_m * max(fix.range_m / fix.height_m, 1.0)
        r = sigma * sigma
        self.last_fix = fix
        if self._t_s is None or t_s - self._t_s > c.max_gap_s or t_s < self._t_s:
            self._n, self._e, self._vn, self._ve = fix.north_m, fix.east_m, 0.0, 0.0
            self._p00, self._p01, self._p11 = r, 0.0, c.init_speed_std_m_s**2
            self._t_s = t_s
            self.fixes = 1
            return
        dt = t_s - self._t_s
        q = c.accel_noise_m_s2**2
        # predict: x' = F x, P' = F P F^T + Q (white acceleration)
        n, e = self._n + self._vn * dt, self._e + self._ve * dt
        p00 = self._p00 + 2.0 * dt * self._p01 + dt * dt * self._p11 + q * dt**4 / 4.0
        p01 = self._p01 + dt * self._p11 + q * dt**3 / 2.0
        p11 = self._p11 + q * dt * dt
        # update with the position fix
        k0, k1 = p00 / (p00 + r), p01 / (p00 + r)
        yn, ye = fix.north_m - n, fix.east_m - e
        self._n, self._vn = n + k0 * yn, self._vn + k1 * yn
        self._e, self._ve = e + k0 * ye, self._ve + k1 * ye
        self._p00, self._p01, self._p11 = (1.0 - k0) * p00, (1.0 - k0) * p01, p11 - k1 * p01
        self._t_s = t_s
        self.fixes += 1

    def predict(self, t_s: float) -> WorldTarget | None:
        """The state extrapolated to clock time ``t_s`` (None: no fix yet, or the last one is
        older than ``max_gap_s``)."""
        if self._t_s is None or t_s - self._t_s > self.config.max_gap_s:
            return None
        dt = max(t_s - self._t_s, 0.0)
        return WorldTarget(
            t_s, self._n + self._vn * dt, self._e + self._ve * dt, self._vn, self._ve, self.fixes
        )

    def predict_through_gap(self, t_s: float) -> WorldTarget | None:
        """The last state extrapolated to ``t_s`` for at most ``coast_horizon_s`` after the last fix,
        its position held after that (velocity 0); None before the first fix. No ``max_gap_s``
        limit: the owner bounds the gap (the coast limit, the search's ``max_s``)."""
        if self._t_s is None:
            return None
        dt = max(t_s - self._t_s, 0.0)
        moving = dt <= self.config.coast_horizon_s
        k = min(dt, self.config.coast_horizon_s)
        vn, ve = (self._vn, self._ve) if moving else (0.0, 0.0)
        return WorldTarget(t_s, self._n + self._vn * k, self._e + self._ve * k, vn, ve, self.fixes)

    def expected_side_px(self, distance_m: float, fx_px: float) -> float | None:
        """The target's ``sqrt(w h)`` in pixels at ``distance_m`` from a camera of focal length
        ``fx_px`` (None: no fix yet)."""
        if not self._side_m or not distance_m > 0:
            return None
        s = sorted(self._side_m)
        n = len(s)
        median = s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])
        return median * fx_px / distance_m

    def drawn(self, world: WorldTarget, header: FrameHeader) -> Box | None:
        """``world``'s ground point drawn in the camera of ``header``, at the size the target has
        there (:meth:`expected_side_px`) with the last box's aspect (None: behind the camera or
        unknown)."""
        pose = CameraPose.from_header(header)
        last = self.last_box
        if pose is None or last is None or not last.area_px2 > 0:
            return None
        veh = (header.vehicle_north_m, header.vehicle_east_m, header.vehicle_down_m)
        uv = project_to_image(
            world.north_m, world.east_m, veh, pose, header.fx_px, header.fy_px, header.cx_px, header.cy_px
        )
        d = math.sqrt((world.north_m - veh[0]) ** 2 + (world.east_m - veh[1]) ** 2 + veh[2] ** 2)
        side = self.expected_side_px(d, header.fx_px)
        if uv is None or side is None or not all(math.isfinite(v) for v in (*uv, side)):
            return None
        aspect = math.sqrt(last.w_px / last.h_px)
        return Box.from_center((uv[0], uv[1], side * aspect, side / aspect))
