"""Targets and their seeded, scripted motion: cars on roads and walking people.

A :class:`TargetPath` (a config-friendly frozen dataclass) describes the route and the speed profile;
:class:`Trajectory` compiles it once into a dense polyline plus a speed-vs-time table, after which the
state at any time is a pure function of ``t_s`` (no stepping state, so ``state(t)`` is the same whatever
was asked before).

Route types (``type``):

- ``waypoints``: straight legs through ``points_ne_m`` (corners rounded with ``corner_radius_m``).
- ``straight``: ``length_m`` along ``heading_deg`` from ``start_ne_m``.
- ``scurve``: a sine of ``amplitude_m`` and ``wavelength_m`` across ``heading_deg`` over ``length_m``.
- ``uturn``: ``length_m`` out, a half circle of ``turn_radius_m`` (``turn_left``), ``length_m`` back.
- ``random``: seeded random manoeuvres (``seed``): legs, turns of random angle and radius, and random
  speed changes including sudden accelerations and stops, over ``duration_s``.

Speed profile (any type): ``speed_m_s`` cruise, limited by ``accel_m_s2`` / ``decel_m_s2``; with
``stop_every_s > 0`` the target stops for ``stop_duration_s`` every ``stop_every_s`` seconds of driving
(stop-and-go). ``start_delay_s`` keeps it parked at the start first. At the end of the route it stops.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from pvtpp.config import from_dict
from pvtpp.fieldchecks import finite, require_finite, require_non_negative, require_positive

__all__ = ["TargetPath", "TargetSpec", "TargetState", "Trajectory", "body_parts"]

PathType = Literal["waypoints", "straight", "scurve", "uturn", "random"]
TargetKind = Literal["car", "person"]

_DT_S = 0.01  # speed-profile integration step
_DS_M = 0.25  # route resampling step
_MAX_HORIZON_S = 1800.0


@dataclass(frozen=True)
class TargetPath:
    """A target's route and speed profile (see the module docstring for the types)."""

    type: PathType = "straight"
    points_ne_m: tuple[tuple[float, float], ...] = ()
    start_ne_m: tuple[float, float] = (0.0, 0.0)
    heading_deg: float = 0.0
    length_m: float = 300.0
    speed_m_s: float = 8.0
    accel_m_s2: float = 2.5
    decel_m_s2: float = 4.0
    amplitude_m: float = 15.0
    wavelength_m: float = 120.0
    turn_radius_m: float = 12.0
    turn_left: bool = True
    corner_radius_m: float = 6.0
    stop_every_s: float = 0.0
    stop_duration_s: float = 3.0
    start_delay_s: float = 0.0
    duration_s: float = 300.0
    seed: int = 0

    def __post_init__(self) -> None:
        where = f"TargetPath({self.type})"
        require_finite(self, "heading_deg", "amplitude_m", "start_ne_m", "points_ne_m")
        if self.type == "waypoints" and len(self.points_ne_m) < 2:
            raise ValueError(f"{where}: points_ne_m needs at least 2 points, got {len(self.points_ne_m)}")
        if self.type == "waypoints":
            pts = np.asarray(self.points_ne_m, dtype=float)
            if np.any(np.hypot(*np.diff(pts, axis=0).T) < 1e-6):
                raise ValueError(f"{where}: points_ne_m has two consecutive equal points")
        require_positive(
            self,
            "speed_m_s",
            "accel_m_s2",
            "decel_m_s2",
            "length_m",
            "wavelength_m",
            "turn_radius_m",
            "duration_s",
        )
        if self.duration_s > _MAX_HORIZON_S:
            raise ValueError(f"{where}: duration_s {self.duration_s} exceeds {_MAX_HORIZON_S}")
        require_non_negative(self, "stop_every_s", "stop_duration_s", "start_delay_s", "corner_radius_m")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<path>") -> TargetPath:
        """Build from a mapping (mission YAML): unknown keys and wrong types raise ``ConfigError``."""
        return from_dict(cls, data, source=source)


@dataclass(frozen=True)
class TargetSpec:
    """One moving object: the tracked target or a look-alike distractor."""

    kind: TargetKind = "car"
    length_m: float = 4.5
    width_m: float = 1.8
    height_m: float = 1.5
    color_bgr: tuple[int, int, int] = (40, 40, 200)
    path: TargetPath = field(default_factory=TargetPath)

    def __post_init__(self) -> None:
        require_positive(self, "length_m", "width_m", "height_m")
        if any(not 0 <= c <= 255 for c in self.color_bgr):
            raise ValueError(f"TargetSpec.color_bgr must be 0..255, got {self.color_bgr}")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<target>") -> TargetSpec:
        return from_dict(cls, data, source=source)


@dataclass(frozen=True)
class TargetState:
    """A target at one instant: position of its ground-contact centre, velocity and heading (NED)."""

    t_s: float
    north_m: float
    east_m: float
    down_m: float
    v_north_m_s: float
    v_east_m_s: float
    heading_deg: float

    @property
    def speed_m_s(self) -> float:
        return math.hypot(self.v_north_m_s, self.v_east_m_s)

    @property
    def position_ned_m(self) -> np.ndarray:
        return np.array([self.north_m, self.east_m, self.down_m])


def _arc(center: np.ndarray, radius: float, a0: float, a1: float) -> np.ndarray:
    n = max(2, int(abs(a1 - a0) * radius / _DS_M) + 1)
    a = np.linspace(a0, a1, n)
    return center + radius * np.column_stack([np.cos(a), np.sin(a)])


def _round_corners(pts: np.ndarray, radius: float) -> np.ndarray:
    """Replace each interior corner of a polyline with a circular arc of up to ``radius``."""
    if radius <= 0 or len(pts) < 3:
        return pts
    out = [pts[0]]
    for i in range(1, len(pts) - 1):
        a, b, c = pts[i - 1], pts[i], pts[i + 1]
        u, v = b - a, c - b
        lu, lv = np.linalg.norm(u), np.linalg.norm(v)
        u, v = u / lu, v / lv
        turn = math.atan2(u[0] * v[1] - u[1] * v[0], float(u @ v))
        if abs(turn) < 1e-3 or abs(abs(turn) - math.pi) < 1e-3:
            out.append(b)
            continue
        d = min(radius * math.tan(abs(turn) / 2), 0.45 * lu, 0.45 * lv)
        r = d / math.tan(abs(turn) / 2)
        p0 = b - u * d
        side = 1.0 if turn > 0 else -1.0  # turn > 0: towards +east of heading (clockwise seen from above)
        normal = np.array([-u[1], u[0]]) * side
        center = p0 + normal * r
        a0 = math.atan2(*(p0 - center)[::-1])
        a1 = a0 + turn
        out.extend(_arc(center, r, a0, a1))
    out.append(pts[-1])
    return np.asarray(out)


def _route(path: TargetPath) -> np.ndarray:
    """The route as an Nx2 (north, east) polyline."""
    start = np.asarray(path.start_ne_m, dtype=float)
    h = math.radians(path.heading_deg)
    fwd = np.array([math.cos(h), math.sin(h)])
    right = np.array([-math.sin(h), math.cos(h)])
    if path.type == "waypoints":
        return _round_corners(np.asarray(path.points_ne_m, dtype=float), path.corner_radius_m)
    if path.type == "straight":
        return np.stack([start, start + fwd * path.length_m])
    if path.type == "scurve":
        x = np.arange(0.0, path.length_m + _DS_M, _DS_M)
        y = path.amplitude_m * np.sin(2 * math.pi * x / path.wavelength_m)
        return start + np.outer(x, fwd) + np.outer(y, right)
    if path.type == "uturn":
        side = -1.0 if path.turn_left else 1.0
        r = path.turn_radius_m
        p1 = start + fwd * path.length_m
        center = p1 + right * side * r
        a0 = math.atan2(*(p1 - center)[::-1])
        arc = _arc(center, r, a0, a0 + side * math.pi)
        p2 = arc[-1]
        return np.vstack([start, arc, p2 - fwd * path.length_m])
    if path.type == "random":
        rng = np.random.default_rng(path.seed)
        pts = [start]
        heading = h
        total = 0.0
        want = path.speed_m_s * path.duration_s * 1.1 + 50.0
        while total < want:
            leg = float(rng.uniform(20.0, 70.0))
            p = pts[-1] + leg * np.array([math.cos(heading), math.sin(heading)])
            pts.append(p)
            total += leg
            heading += float(rng.choice([-1.0, 1.0]) * rng.uniform(math.radians(20), math.radians(120)))
        return _round_corners(np.asarray(pts), float(rng.uniform(0.8, 1.5)) * path.corner_radius_m + 4.0)
    raise ValueError(f"TargetPath: unknown type {path.type!r}")


def _speed_schedule(path: TargetPath, n: int) -> np.ndarray:
    """Desired speed at each integration step (before acceleration limits)."""
    t = np.arange(n) * _DT_S
    want = np.full(n, path.speed_m_s)
    if path.type == "random":
        rng = np.random.default_rng([path.seed, 1])
        tk = 0.0
        while tk < n * _DT_S:
            dur = float(rng.uniform(3.0, 10.0))
            r = float(rng.random())
            if r < 0.15:
                level = 0.0  # stop
                dur = float(rng.uniform(1.0, 4.0))
            elif r < 0.45:
                level = float(rng.uniform(0.3, 0.7))
            else:
                level = float(rng.uniform(0.8, 1.3))
            sel = (t >= tk) & (t < tk + dur)
            want[sel] = path.speed_m_s * level
            tk += dur
    want[t < path.start_delay_s] = 0.0
    return want


class Trajectory:
    """A compiled :class:`TargetPath`: state at any time, as a pure function of ``t_s``."""

    def __init__(self, path: TargetPath) -> None:
        self.path = path
        route = _route(path)
        seg = np.hypot(*np.diff(route, axis=0).T)
        keep = np.concatenate([[True], seg > 1e-9])
        route = route[keep]
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route, axis=0).T))])
        self.length_m = float(s[-1])
        # resample densely so that heading interpolation is smooth
        sd = np.linspace(0.0, self.length_m, max(2, int(self.length_m / _DS_M) + 1))
        self._s = sd
        self._n = np.interp(sd, s, route[:, 0])
        self._e = np.interp(sd, s, route[:, 1])
        d = np.gradient(np.column_stack([self._n, self._e]), sd, axis=0)
        self._heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        self._integrate_speed()

    def _integrate_speed(self) -> None:
        p = self.path
        n = round(p.duration_s / _DT_S) + 1
        want = _speed_schedule(p, n)
        v = np.zeros(n)
        s = np.zeros(n)
        drive_s = 0.0
        stopped_until = -1.0
        vi, si = 0.0, 0.0
        for i in range(1, n):
            t = i * _DT_S
            target = want[i]
            if p.stop_every_s > 0 and t >= p.start_delay_s:
                if t < stopped_until:
                    target = 0.0
                elif drive_s >= p.stop_every_s:
                    stopped_until = t + p.stop_duration_s + vi / p.decel_m_s2
                    drive_s = 0.0
                    target = 0.0
                else:
                    drive_s += _DT_S
            # brake to stop exactly at the end of the route
            remaining = self.length_m - si
            v_end = math.sqrt(max(0.0, 2.0 * p.decel_m_s2 * remaining))
            target = min(target, v_end)
            if target > vi:
                vi = min(target, vi + p.accel_m_s2 * _DT_S)
            else:
                vi = max(target, vi - p.decel_m_s2 * _DT_S)
            si = min(self.length_m, si + vi * _DT_S)
            if si >= self.length_m:
                vi = 0.0
            v[i], s[i] = vi, si
        self._t = np.arange(n) * _DT_S
        self._v = v
        self._sv = s

    @property
    def duration_s(self) -> float:
        return float(self._t[-1])

    def polyline_ne_m(self) -> np.ndarray:
        """The route as a dense Nx2 (north, east) polyline (for drawing roads)."""
        return np.column_stack([self._n, self._e])

    def distance_m(self, t_s: float) -> float:
        return float(np.interp(t_s, self._t, self._sv))

    def state(self, t_s: float) -> TargetState:
        finite("Trajectory.state: t_s", t_s)
        s = float(np.interp(t_s, self._t, self._sv))
        v = float(np.interp(t_s, self._t, self._v)) if t_s <= self._t[-1] else 0.0
        n = float(np.interp(s, self._s, self._n))
        e = float(np.interp(s, self._s, self._e))
        h = float(np.interp(s, self._s, self._heading))
        hd = (math.degrees(h) + 180.0) % 360.0 - 180.0
        return TargetState(float(t_s), n, e, 0.0, v * math.cos(h), v * math.sin(h), hd)


def body_parts(
    spec: TargetSpec, distance_m: float = 0.0
) -> list[tuple[tuple[float, float, float, float, float, float], tuple[int, int, int]]]:
    """The target's 3D body as boxes in its own frame (x forward, y right, z down, origin at ground centre).

    Each part is ``((x0, x1, y0, y1, z0, z1), color_bgr)``; the union stays inside the spec's extent box.
    ``distance_m`` (distance travelled) animates a walking person's legs and arms.
    """
    L, W, H = spec.length_m, spec.width_m, spec.height_m
    c = spec.color_bgr
    dark = (30, 30, 34)
    if spec.kind == "car":
        body_h = 0.6 * H
        lamp_h = (-0.5 * H, -0.4 * H)
        return [
            ((-L / 2, L / 2, -W / 2, W / 2, -body_h, -0.18 * H), c),
            ((-0.42 * L, 0.42 * L, -0.47 * W, 0.47 * W, -0.18 * H, 0.0), dark),  # wheels / underbody
            ((-0.3 * L, 0.18 * L, -0.45 * W, 0.45 * W, -0.95 * H, -body_h), (70, 60, 55)),  # glass
            ((-0.28 * L, 0.16 * L, -0.43 * W, 0.43 * W, -H, -0.95 * H), c),  # roof
            ((0.49 * L, L / 2, -0.45 * W, -0.25 * W, *lamp_h), (200, 235, 245)),  # headlights
            ((0.49 * L, L / 2, 0.25 * W, 0.45 * W, *lamp_h), (200, 235, 245)),
            ((-L / 2, -0.49 * L, -0.45 * W, -0.25 * W, *lamp_h), (40, 30, 190)),  # tail lights
            ((-L / 2, -0.49 * L, 0.25 * W, 0.45 * W, *lamp_h), (40, 30, 190)),
            ((0.1 * L, 0.16 * L, -W / 2, -0.45 * W, -0.7 * H, -0.62 * H), dark),  # door handles / mirrors
            ((0.1 * L, 0.16 * L, 0.45 * W, W / 2, -0.7 * H, -0.62 * H), dark),
        ]
    # person: two legs swinging with the stride, torso, two arms, head
    skin = (120, 150, 200)
    trousers = (70, 50, 40)
    swing = 0.3 * L * math.sin(2 * math.pi * distance_m / 1.4)  # one stride cycle every 1.4 m
    leg = 0.2 * L
    arm = 0.15 * L
    return [
        ((swing - leg, swing + leg, -0.4 * W, -0.05 * W, -0.47 * H, 0.0), trousers),
        ((-swing - leg, -swing + leg, 0.05 * W, 0.4 * W, -0.47 * H, 0.0), trousers),
        ((-0.35 * L, 0.35 * L, -0.32 * W, 0.32 * W, -0.83 * H, -0.47 * H), c),
        ((-0.6 * swing - arm, -0.6 * swing + arm, -W / 2, -0.33 * W, -0.82 * H, -0.5 * H), c),
        ((0.6 * swing - arm, 0.6 * swing + arm, 0.33 * W, W / 2, -0.82 * H, -0.5 * H), c),
        ((-0.3 * L, 0.3 * L, -0.2 * W, 0.2 * W, -H, -0.86 * H), skin),
    ]
