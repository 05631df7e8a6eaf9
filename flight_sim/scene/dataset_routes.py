"""Randomised manoeuvre sequences for ``flight-sim dataset --routes random-turns`` (tracker training).

Each sequence gets its own target (a car or a person, ``--targets``), route, look-alikes, trees and
chase camera, all drawn from the export seed and the sequence index, so an export is reproducible:

- routes: a 90 degree turn, a zig-zag, a U-turn, an S-bend, a square loop or the seeded ``random``
  path (legs, turns, braking and stops); the first corner comes 1-2.5 s into the sequence, so the
  target's aspect rotates in the image while the camera follows;
- speeds: cars 6-14 m/s, sometimes braking to a stop (``stop_every_s``); people walk (1.2-2 m/s) or
  run (3-5 m/s);
- look-alikes: 0-3 of the target's kind in nearly its colour, driving alongside (a parallel lane,
  overtaking or falling back) or crossing the route ahead at about the time the target gets there;
- trees: 0-4 canopies over the first part of the route (cars pass under them);
- camera: the missions' geometry, a chase camera about 20 m behind and 25 m up (80 deg lens) for a
  car, 8 m / 15 m through a 50 deg lens for a person (``flight_sim.scene.library``), with the lag and
  pointing jitter of a gimbal loop.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from flight_sim.scene.chase import ChaseSpec
from flight_sim.scene.library import (
    ALTITUDE_M,
    BEHIND_M,
    FOLLOW_PERSON,
    PERSON_ALTITUDE_M,
    PERSON_BEHIND_M,
    PERSON_HFOV_DEG,
)
from flight_sim.scene.scenarios import OccluderSpec, Scenario
from flight_sim.scene.targets import TargetPath, TargetSpec, Trajectory

__all__ = ["ROUTE_MODES", "ROUTE_SHAPES", "TARGET_KINDS", "manoeuvre_sequence"]

#: ``--routes``: the scenario as it is, or a random manoeuvre per sequence
ROUTE_MODES = ("scenario", "random-turns")
ROUTE_SHAPES = ("turn90", "zigzag", "uturn", "sbend", "loop", "random")
TARGET_KINDS = ("car", "person")


def _unit(heading: float) -> np.ndarray:
    return np.array([math.cos(heading), math.sin(heading)])


def _route(rng: np.random.Generator, kind: str, speed: float) -> TargetPath:
    shape = ROUTE_SHAPES[int(rng.integers(len(ROUTE_SHAPES)))]
    h = float(rng.uniform(-math.pi, math.pi))
    lead = speed * float(rng.uniform(1.0, 2.5))  # metres before the first corner
    side = float(rng.choice([-1.0, 1.0]))
    scale = 1.0 if kind == "car" else 0.25
    corner = float(rng.uniform(6.0, 14.0)) * scale
    brake = kind == "car" and rng.random() < 0.3
    stops = {"stop_every_s": float(rng.uniform(2.0, 4.0)), "stop_duration_s": 1.5} if brake else {}
    common = {"speed_m_s": speed, "accel_m_s2": float(rng.uniform(2.0, 4.5)), "decel_m_s2": 6.0, **stops}

    def waypoints(turns: list[tuple[float, float]]) -> TargetPath:
        pts = [np.zeros(2), lead * _unit(h)]
        heading = h
        for angle, leg in turns:
            heading += angle
            pts.append(pts[-1] + leg * _unit(heading))
        points = tuple((float(p[0]), float(p[1])) for p in pts)
        return TargetPath(type="waypoints", points_ne_m=points, corner_radius_m=corner, **common)

    far = 60.0 * speed
    if shape == "turn90":
        return waypoints([(side * math.pi / 2, far)])
    if shape == "zigzag":
        leg = float(rng.uniform(25.0, 40.0)) * scale
        return waypoints([(side * math.pi / 2, leg), (-side * math.pi / 2, leg), (side * 0.8, far)])
    if shape == "loop":
        leg = float(rng.uniform(20.0, 30.0)) * scale
        quarter = side * math.pi / 2
        return waypoints([(quarter, leg), (quarter, leg), (quarter, leg), (quarter, far)])
    if shape == "uturn":
        return TargetPath(
            type="uturn", heading_deg=math.degrees(h), length_m=lead, turn_radius_m=corner,
            turn_left=bool(side < 0), **common,
        )  # fmt: skip
    if shape == "sbend":
        return TargetPath(
            type="scurve", heading_deg=math.degrees(h), length_m=far,
            amplitude_m=float(rng.uniform(5.0, 15.0)) * scale,
            wavelength_m=float(rng.uniform(60.0, 120.0)) * scale, **common,
        )  # fmt: skip
    return TargetPath(
        type="random", heading_deg=math.degrees(h), seed=int(rng.integers(2**31 - 1)),
        corner_radius_m=corner, **common,
    )  # fmt: skip


def _near(rng: np.random.Generator, colour: tuple[int, int, int]) -> tuple[int, int, int]:
    return tuple(int(np.clip(c + rng.integers(-15, 16), 0, 255)) for c in colour)  # type: ignore[return-value]


def _look_alikes(
    rng: np.random.Generator, target: TargetSpec, traj: Trajectory, duration_s: float
) -> tuple[TargetSpec, ...]:
    out = []
    lane = 3.5 if target.kind == "car" else 1.2
    for _ in range(int(rng.integers(0, 4))):
        t_meet = float(rng.uniform(0.5, duration_s))
        s = traj.state(t_meet)
        p = np.array([s.north_m, s.east_m])
        h = math.radians(s.heading_deg)
        speed = max(0.5, target.path.speed_m_s * float(rng.uniform(0.6, 1.5)))
        if rng.random() < 0.5:  # alongside: a parallel lane, met at t_meet
            off = float(rng.choice([-1.0, 1.0])) * lane
            start = p + off * _unit(h + math.pi / 2) - speed * t_meet * _unit(h)
            heading = h
        else:  # crossing the route at t_meet
            heading = h + float(rng.choice([-1.0, 1.0])) * float(rng.uniform(math.pi / 3, 2 * math.pi / 3))
            start = p - speed * t_meet * _unit(heading)
        path = TargetPath(
            type="straight", start_ne_m=(float(start[0]), float(start[1])), heading_deg=math.degrees(heading),
            length_m=speed * (duration_s + 30.0), speed_m_s=speed, accel_m_s2=20.0,
        )  # fmt: skip
        moving = path if rng.random() < 0.85 else dataclasses.replace(path, start_delay_s=300.0)
        out.append(dataclasses.replace(target, color_bgr=_near(rng, target.color_bgr), path=moving))
    return tuple(out)


def _trees(rng: np.random.Generator, traj: Trajectory, duration_s: float) -> tuple[OccluderSpec, ...]:
    out = []
    for _ in range(int(rng.integers(0, 5)) if rng.random() < 0.5 else 0):
        s = traj.state(float(rng.uniform(0.5, duration_s)))
        off = float(rng.uniform(-3.5, 3.5))
        h = math.radians(s.heading_deg) + math.pi / 2
        out.append(
            OccluderSpec(
                kind="tree", north_m=s.north_m + off * math.cos(h), east_m=s.east_m + off * math.sin(h),
                length_m=float(rng.uniform(6.0, 9.0)), width_m=float(rng.uniform(6.0, 9.0)),
                height_m=float(rng.uniform(8.0, 11.0)), canopy_base_m=float(rng.uniform(3.2, 4.5)),
            )
        )  # fmt: skip
    return tuple(out)


def manoeuvre_sequence(
    base: Scenario,
    kinds: tuple[str, ...],
    rng: np.random.Generator,
    index: int,
    n_frames: int,
    world_seed: int,
) -> tuple[Scenario, ChaseSpec]:
    """Sequence ``index``'s scenario (``base`` with a random target, route, look-alikes and trees) and
    its chase camera; the target kind cycles through ``kinds``."""
    bad = [k for k in kinds if k not in TARGET_KINDS]
    if not kinds or bad:
        raise ValueError(f"targets: unknown kind(s) {bad or kinds} (known: {', '.join(TARGET_KINDS)})")
    kind = kinds[index % len(kinds)]
    colour = tuple(int(c) for c in rng.integers(20, 236, 3))
    duration_s = n_frames / base.camera.fps + 1.0
    if kind == "car":
        speed = float(rng.uniform(6.0, 14.0))
        spec = TargetSpec(kind="car", color_bgr=colour, path=_route(rng, kind, speed))
        behind, alt, camera = BEHIND_M, ALTITUDE_M, base.camera
    else:
        speed = float(rng.uniform(1.2, 2.0)) if rng.random() < 0.5 else float(rng.uniform(3.0, 5.0))
        spec = dataclasses.replace(FOLLOW_PERSON.target, color_bgr=colour, path=_route(rng, kind, speed))
        behind, alt = PERSON_BEHIND_M, PERSON_ALTITUDE_M
        camera = dataclasses.replace(base.camera, hfov_deg=PERSON_HFOV_DEG)
    traj = Trajectory(spec.path)
    sc = dataclasses.replace(
        base,
        id=base.id,
        duration_s=duration_s,
        camera=camera,
        target=spec,
        distractors=_look_alikes(rng, spec, traj, duration_s),
        occluders=_trees(rng, traj, duration_s) if kind == "car" else (),
    )
    chase = ChaseSpec(
        behind_m=behind * float(rng.uniform(0.85, 1.15)),
        altitude_m=alt * float(rng.uniform(0.85, 1.15)),
        lateral_m=float(rng.uniform(-0.1, 0.1)) * behind,
        lag_s=float(rng.uniform(0.2, 0.9)),
        jitter_deg=float(rng.uniform(0.5, 2.5)),
        jitter_period_s=float(rng.uniform(3.0, 8.0)),
        seed=world_seed,
    )
    return sc, chase
