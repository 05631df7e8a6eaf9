"""Named, versioned scenarios: world, vehicle start, target behaviour, camera, wind and seed.

A :class:`Scenario` is a frozen dataclass tree built only from config-friendly types, so a mission can
override any part of it, either with :func:`dataclasses.replace` or from a mapping with
:meth:`Scenario.override` (which goes through ``pvtpp.config`` and rejects unknown keys)::

    sc = get_scenario("follow-car-v0")
    sc = sc.override({"target": {"path": {"type": "waypoints", "points_ne_m": [[0, 0], [80, 0]], "speed_m_s": 8}}})

Scenarios live in :data:`SCENARIOS` (a :class:`pvtpp.registry.Registry` with versioned ids; a bare
name such as ``follow-car`` picks the highest version). The library itself is
:mod:`flight_sim.scene.library`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from flight_sim.scene.targets import TargetSpec
from pvtpp.config import from_dict, to_dict
from pvtpp.fieldchecks import (
    positive,
    require_finite,
    require_in_range,
    require_non_negative,
    require_positive,
)
from pvtpp.registry import Registry, UnknownEntryError

__all__ = [
    "SCENARIOS",
    "CameraSpec",
    "GimbalShakeSpec",
    "GroundSpec",
    "LightingSpec",
    "OccluderSpec",
    "Scenario",
    "UnknownEntryError",
    "WindSpec",
    "get_scenario",
    "list_scenarios",
]


@dataclass(frozen=True)
class CameraSpec:
    """The synthetic gimbal camera: intrinsics, frame rate and image-formation effects."""

    width_px: int = 640
    height_px: int = 480
    hfov_deg: float = 80.0
    fps: float = 30.0
    exposure_s: float = 0.008  # open-shutter time; motion blur integrates camera motion over it
    noise_std: float = 2.5  # sensor noise (grey levels, Gaussian)
    motion_blur: bool = True
    jpeg_quality: int = 0  # 0 = no compression artefacts; 1..100 = JPEG round trip at that quality

    def __post_init__(self) -> None:
        require_positive(self, "fps")
        if self.width_px < 16 or self.height_px < 16:
            raise ValueError(f"CameraSpec: image {self.width_px}x{self.height_px} is too small (min 16x16)")
        require_in_range(self, "hfov_deg", 1, 170)
        if not 0.0 <= self.exposure_s <= 1.0 / self.fps:
            raise ValueError(f"CameraSpec.exposure_s must be in [0, 1/fps], got {self.exposure_s}")
        require_in_range(self, "noise_std", 0, 64)
        if not 0 <= self.jpeg_quality <= 100:
            raise ValueError(f"CameraSpec.jpeg_quality must be 0 (off) or 1..100, got {self.jpeg_quality}")

    def exposure_steps(self, physics_hz: int) -> int:
        """Whole physics steps the shutter is open: a frame on step ``s`` is exposed from step
        ``s - exposure_steps`` (the pose there is the motion blur's start pose)."""
        return round(self.exposure_s * physics_hz)


@dataclass(frozen=True)
class WindSpec:
    """Wind acting on the vehicle (used by the dynamics, not by the renderer)."""

    mean_ne_m_s: tuple[float, float] = (0.0, 0.0)
    gust_std_m_s: float = 0.0

    def __post_init__(self) -> None:
        require_finite(self, "mean_ne_m_s")
        require_non_negative(self, "gust_std_m_s")


@dataclass(frozen=True)
class GimbalShakeSpec:
    """What the gimbal's stabilisation leaves of the airframe's motion: a seeded, band-limited
    residual on the camera's pitch and yaw (a damped oscillator driven by white noise, per axis).

    ``rms_deg`` 0 is a perfect gimbal. A light two-axis gimbal on a small quad in gusty air keeps a
    few tenths of a degree at a few hertz (vibration, gust-driven attitude changes it cannot cancel
    fully). The residual is the camera's *actual* attitude: it is rendered, reported in
    GIMBAL_DEVICE_ATTITUDE_STATUS and in each frame header, as a gimbal IMU would measure it.
    """

    rms_deg: float = 0.0
    freq_hz: float = 3.0
    damping: float = 0.3

    def __post_init__(self) -> None:
        require_in_range(self, "rms_deg", 0, 5)
        require_in_range(self, "freq_hz", 0.1, 30)
        require_in_range(self, "damping", 0.05, 2)


@dataclass(frozen=True)
class OccluderSpec:
    """A static occluder standing on the ground: a tree (trunk + canopy) or a building (box)."""

    kind: Literal["tree", "building"] = "tree"
    north_m: float = 0.0
    east_m: float = 0.0
    length_m: float = 6.0  # building footprint along yaw / canopy diameter
    width_m: float = 6.0
    height_m: float = 8.0
    yaw_deg: float = 0.0
    canopy_base_m: float = 3.0  # trees: height of the canopy's underside (a car fits below it)

    def __post_init__(self) -> None:
        require_finite(self, "north_m", "east_m")
        require_positive(self, "length_m", "width_m", "height_m")
        if self.kind == "tree" and not 0 <= self.canopy_base_m < self.height_m:
            raise ValueError("OccluderSpec: a tree's canopy_base_m must be in [0, height_m)")


@dataclass(frozen=True)
class GroundSpec:
    """The flat textured ground: fields, roads (under every car path, plus extra ones) and water."""

    texture_res_m: float = 0.25  # metres per ground-texture pixel
    margin_m: float = 120.0  # texture extends this far beyond every path
    max_texture_px: int = 4096
    n_water: int = 2
    n_extra_roads: int = 3
    road_width_m: float = 7.0
    footpath_width_m: float = 2.5
    detail: bool = True  # a fine tiled detail layer on top of the coarse texture
    sky_bgr: tuple[int, int, int] = (235, 200, 160)

    def __post_init__(self) -> None:
        require_in_range(self, "texture_res_m", 0.02, 5)
        require_in_range(self, "max_texture_px", 256, 8192)
        require_non_negative(self, "margin_m", "n_water", "n_extra_roads")
        require_positive(self, "road_width_m", "footpath_width_m")


@dataclass(frozen=True)
class LightingSpec:
    """Sun direction, ambient light and slow global brightness changes (clouds)."""

    sun_azimuth_deg: float = 135.0
    sun_elevation_deg: float = 50.0
    ambient: float = 0.45
    gain_variation: float = 0.15  # peak relative brightness change over time
    variation_period_s: float = 20.0
    tint_variation: float = 0.04  # colour-temperature wobble (relative, blue vs red)
    cloud_shadow: float = 0.3  # darkening under drifting cloud shadows (0 = none)
    cloud_drift_ne_m_s: tuple[float, float] = (3.0, 1.5)

    def __post_init__(self) -> None:
        require_finite(self, "sun_azimuth_deg", "cloud_drift_ne_m_s")
        require_in_range(self, "sun_elevation_deg", 5, 90)
        require_in_range(self, "ambient", 0, 1)
        require_in_range(self, "gain_variation", 0, 1, hi_open=True)
        require_positive(self, "variation_period_s")
        require_in_range(self, "tint_variation", 0, 0.5, hi_open=True)
        require_in_range(self, "cloud_shadow", 0, 1, hi_open=True)


@dataclass(frozen=True)
class Scenario:
    """Everything that defines one simulated follow-target run (except the companion)."""

    id: str
    description: str
    seed: int = 0
    duration_s: float = 60.0
    vehicle_start_ned_m: tuple[float, float, float] = (-20.0, 0.0, -25.0)
    vehicle_start_yaw_deg: float = 0.0
    gimbal_start_pitch_deg: float = -51.3
    camera: CameraSpec = field(default_factory=CameraSpec)
    wind: WindSpec = field(default_factory=WindSpec)
    gimbal_shake: GimbalShakeSpec = field(default_factory=GimbalShakeSpec)
    target: TargetSpec = field(default_factory=TargetSpec)
    distractors: tuple[TargetSpec, ...] = ()
    occluders: tuple[OccluderSpec, ...] = ()
    ground: GroundSpec = field(default_factory=GroundSpec)
    lighting: LightingSpec = field(default_factory=LightingSpec)

    def __post_init__(self) -> None:
        require_finite(
            self, "duration_s", "vehicle_start_yaw_deg", "gimbal_start_pitch_deg", "vehicle_start_ned_m"
        )
        positive(f"Scenario {self.id!r}: duration_s", self.duration_s)
        if self.vehicle_start_ned_m[2] > 0:
            raise ValueError(f"Scenario {self.id!r}: the vehicle starts below the ground (down > 0)")
        if not -90.0 <= self.gimbal_start_pitch_deg <= 30.0:
            raise ValueError(f"Scenario {self.id!r}: gimbal_start_pitch_deg must be in [-90, 30]")
        if self.target.path.duration_s < self.duration_s:
            raise ValueError(
                f"Scenario {self.id!r}: target.path.duration_s ({self.target.path.duration_s} s) is shorter than "
                f"the scenario's duration_s ({self.duration_s} s)"
            )

    @property
    def n_frames(self) -> int:
        """Camera frames in ``duration_s`` (frame f is exposed at ``f / fps``)."""
        return math.floor(self.duration_s * self.camera.fps + 1e-9)

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
        return from_dict(cls, data, source=source)

    def with_overrides(self, overrides: list[str] | tuple[str, ...]) -> Scenario:
        """A copy with ``a.b=value`` overrides applied (the CLIs' ``--set``); errors name the key."""
        from pvtpp.config import apply_overrides

        if not overrides:
            return self
        data = apply_overrides(self.to_dict(), overrides)
        return Scenario.from_dict(data, source=f"{self.id} (with --set {', '.join(overrides)})")

    def override(self, changes: Mapping[str, Any], source: str = "<override>") -> Scenario:
        """A copy with ``changes`` deep-merged in; a mapping holding a ``type`` key (a path) replaces whole."""
        return Scenario.from_dict(_merge(self.to_dict(), changes), source=source)


def _merge(base: Any, changes: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in changes.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict) and "type" not in v:
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


SCENARIOS = Registry("scenario")

_LIB = "flight_sim.scene.library"
SCENARIOS.register("follow-car-v0", f"{_LIB}:FOLLOW_CAR", "a car on a straight country road at 8 m/s")
SCENARIOS.register(
    "follow-car-v1",
    f"{_LIB}:FOLLOW_CAR_V1",
    "the same road in gusty crosswind, with 0.75 deg RMS gimbal shake",
)
SCENARIOS.register("follow-car-scurve-v0", f"{_LIB}:FOLLOW_CAR_SCURVE", "a car on an S-curve road")
SCENARIOS.register(
    "follow-car-uturn-v0", f"{_LIB}:FOLLOW_CAR_UTURN", "a car drives out, makes a tight U-turn and comes back"
)
SCENARIOS.register(
    "follow-car-stopgo-v0", f"{_LIB}:FOLLOW_CAR_STOPGO", "stop-and-go traffic: stops and sudden accelerations"
)
SCENARIOS.register(
    "follow-person-v0", f"{_LIB}:FOLLOW_PERSON", "a person walking along footpaths with corners"
)
SCENARIOS.register(
    "follow-person-v1",
    f"{_LIB}:FOLLOW_PERSON_V1",
    "the walker of follow-person-v0 filmed from 8 m behind at 15 m through a 50 deg lens",
)
SCENARIOS.register(
    "follow-car-occlusion-v0",
    f"{_LIB}:FOLLOW_CAR_OCCLUSION",
    "a car under roadside trees and past buildings: partial and full occlusion",
)
SCENARIOS.register(
    "follow-car-distractors-v0",
    f"{_LIB}:FOLLOW_CAR_DISTRACTORS",
    "a red car with look-alike red cars overtaking and oncoming",
)
SCENARIOS.register(
    "follow-car-random-v0",
    f"{_LIB}:FOLLOW_CAR_RANDOM",
    "seeded random manoeuvres: turns, speed changes, stops",
)
SCENARIOS.register(
    "follow-car-overtake-v0",
    f"{_LIB}:FOLLOW_CAR_OVERTAKE",
    "gusty road; a look-alike overtakes and cuts in, another crosses ahead",
)
SCENARIOS.register(
    "follow-car-trees-v0",
    f"{_LIB}:FOLLOW_CAR_TREES",
    "an avenue of trees over the road, a parked and an oncoming look-alike",
)
SCENARIOS.register(
    "follow-car-canopy-v0",
    f"{_LIB}:FOLLOW_CAR_CANOPY",
    "the car stops 5 s under a wide tree and drives on (the track is lost and comes back)",
)


def get_scenario(id: str) -> Scenario:
    """The scenario registered as ``id`` (a bare name picks its highest version).

    Raises :class:`pvtpp.registry.UnknownEntryError` (a ``KeyError``) listing the known ids.
    """
    entry = SCENARIOS.resolve(id)
    sc = entry.load()
    if not isinstance(sc, Scenario):
        raise TypeError(f"scenario {entry.id!r} -> {entry.target} is a {type(sc).__name__}, not a Scenario")
    return sc


def list_scenarios() -> list[Scenario]:
    """Every registered scenario, sorted by id."""
    return [get_scenario(i) for i in SCENARIOS.ids()]
