"""Mission specs: what to fly, with which tracker, predictor and latency, for how long.

A mission is one YAML file loaded with :func:`pvtpp.config.load_config` into :class:`MissionSpec`
(unknown keys are rejected with the key and the file named)::

    name: follow-car-s-curve
    seed: 7
    duration_s: 60
    scenario: follow-car-scurve-v0                # flight_sim scenario id
    target: {path: {type: waypoints, points_ne_m: [[0, 0], [80, 0], [120, 40]], speed_m_s: 8}}
    tracker: {name: siamrpn-mobilev2, checkpoint: null}
    latency: {profile: xavier-siamrpn-mobilev2}   # or {profile: 45ms} = {fixed_ms: 45}, or "measured" / {profile: measured}
    predictor: {name: pvtpp-m}
    control: {standoff_m: 20, altitude_m: 25}
    clock: lockstep                               # or realtime

:func:`validate_spec` then checks every id against its registry (scenario, tracker, predictor,
latency profile) and the target override against the simulator's own path parser, so a bad field
fails with a clear message before any process starts.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pvtpp.config import ConfigError, load_config, to_dict
from pvtpp.fieldchecks import at_least, require_in_range
from pvtpp.registry import Registry

__all__ = [
    "MEASURED",
    "ControlSpec",
    "LatencyChoice",
    "MissionSpec",
    "PredictorSpec",
    "TargetOverride",
    "TrackerSpec",
    "load_spec",
    "spec_to_dict",
    "validate_spec",
    "with_latency",
    "with_predictor",
]

log = logging.getLogger(__name__)

#: the latency "profile" that means: time the real computation on the wall clock
MEASURED = "measured"


@dataclass(frozen=True)
class TrackerSpec:
    """The tracker by registry id, its weights, and its own settings (``config``: the fields of the
    tracker's ``config_class``, e.g. ``gt-noise``'s noise, drift and dropouts; its seed defaults to
    the mission's)."""

    name: str
    checkpoint: Path | None = None
    config: dict[str, Any] | None = None


@dataclass(frozen=True)
class PredictorSpec:
    name: str = "none"
    checkpoint: Path | None = None


@dataclass(frozen=True)
class LatencyChoice:
    """Exactly one of a registered profile id (or ``measured``) and a fixed latency in ms.

    ``profile`` also takes the one fixed-latency syntax (``45ms``, also ``fixed:45``;
    :func:`pvtpp.bench.latency.parse_fixed_ms`): ``{profile: 45ms}`` is ``{fixed_ms: 45}``."""

    profile: str | None = None
    fixed_ms: float | None = None

    def __post_init__(self) -> None:
        from pvtpp.bench.latency import parse_fixed_ms

        if (self.profile is None) == (self.fixed_ms is None):
            raise ValueError(
                "latency: give exactly one of 'profile' (a profile id or 'measured') and 'fixed_ms'"
            )
        if self.profile is not None:
            try:
                ms = parse_fixed_ms(self.profile.strip())
            except ValueError as exc:
                raise ValueError(f"latency.profile: {exc}") from None
            if ms is not None:
                if not (math.isfinite(ms) and ms >= 0.0):
                    raise ValueError(
                        f"latency.profile {self.profile!r}: a fixed latency must be finite and >= 0 ms"
                    )
                object.__setattr__(self, "profile", None)
                object.__setattr__(self, "fixed_ms", ms)
        if self.fixed_ms is not None and not (math.isfinite(self.fixed_ms) and self.fixed_ms >= 0.0):
            raise ValueError(f"latency.fixed_ms must be a finite number >= 0, got {self.fixed_ms!r}")
        if self.profile is not None and not self.profile.strip():
            raise ValueError("latency.profile must not be empty")

    @property
    def measured(self) -> bool:
        return self.profile == MEASURED

    @property
    def label(self) -> str:
        """Short text for tables: the profile id, ``measured`` or ``45ms``."""
        if self.profile is not None:
            return self.profile
        return f"{self.fixed_ms:g}ms"

    @classmethod
    def parse(cls, text: str) -> LatencyChoice:
        """A command-line value: a fixed latency in the one syntax (``45ms``, also ``fixed:45``;
        :func:`pvtpp.bench.latency.parse_fixed_ms`), ``measured`` or a profile id."""
        return cls(profile=text.strip())


@dataclass(frozen=True)
class TargetOverride:
    """Overrides of the scenario's target; ``path`` is handed to flight_sim's own path parser."""

    path: dict[str, Any] | None = None


@dataclass(frozen=True)
class ControlSpec:
    standoff_m: float = 20.0
    altitude_m: float = 25.0
    # horizontal geofence around home (the companion's safety.limits.geofence_radius_m); None keeps
    # the companion's conservative default (150 m): a follow that drives farther must say so
    geofence_radius_m: float | None = None

    def __post_init__(self) -> None:
        # sane ranges for a follow flight: the altitude below the usual 120 m ceiling for small
        # UAVs, the stand-off within the camera's useful range
        require_in_range(self, "standoff_m", 1.0, 500.0, where="control")
        require_in_range(self, "altitude_m", 1.0, 120.0, where="control")
        if self.geofence_radius_m is not None and not (
            math.isfinite(self.geofence_radius_m) and self.geofence_radius_m > self.standoff_m
        ):
            raise ValueError(
                f"control.geofence_radius_m must be finite and larger than standoff_m, got {self.geofence_radius_m}"
            )


@dataclass(frozen=True)
class MissionSpec:
    name: str
    duration_s: float
    scenario: str
    tracker: TrackerSpec
    seed: int = 0
    target: TargetOverride = field(default_factory=TargetOverride)
    latency: LatencyChoice | Literal["measured"] = field(
        default_factory=lambda: LatencyChoice(profile=MEASURED)
    )
    predictor: PredictorSpec = field(default_factory=PredictorSpec)
    control: ControlSpec = field(default_factory=ControlSpec)
    clock: Literal["lockstep", "realtime"] = "lockstep"

    def __post_init__(self) -> None:
        if self.latency == MEASURED:
            object.__setattr__(self, "latency", LatencyChoice(profile=MEASURED))
        if not self.name.strip():
            raise ValueError("name must not be empty")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0.0):
            raise ValueError(f"duration_s must be a positive number of seconds, got {self.duration_s}")
        at_least("seed", self.seed, 0)
        lat = self.latency
        assert isinstance(lat, LatencyChoice)
        if self.clock == "lockstep" and lat.measured:
            raise ValueError(
                "latency 'measured' needs clock: realtime (a lockstep run emulates latency from a profile)"
            )

    @property
    def latency_spec(self) -> LatencyChoice:
        assert isinstance(self.latency, LatencyChoice)
        return self.latency


def load_spec(path: str | Path, overrides: Iterable[str] = ()) -> MissionSpec:
    """Read and type-check a mission file (raises :class:`ConfigError` naming file and key)."""
    return load_config(MissionSpec, path, overrides)


def spec_to_dict(spec: MissionSpec) -> dict[str, Any]:
    """Plain data for YAML/JSON (round-trips through :func:`pvtpp.config.from_dict`)."""
    data = to_dict(spec)
    data["latency"] = {k: v for k, v in data["latency"].items() if v is not None}
    for key in ("tracker", "predictor"):
        if data[key].get("checkpoint") is None:
            data[key].pop("checkpoint", None)
    if data["tracker"].get("config") is None:
        data["tracker"].pop("config", None)
    if data["target"].get("path") is None:
        data.pop("target")
    return data


def with_predictor(spec: MissionSpec, name: str) -> MissionSpec:
    return dataclasses.replace(spec, predictor=PredictorSpec(name=name))


def with_latency(spec: MissionSpec, latency: LatencyChoice) -> MissionSpec:
    return dataclasses.replace(spec, latency=latency)


def _default_scenario_check() -> Callable[[str], None] | None:
    try:
        from flight_sim.scene import scenarios
    except ImportError:
        return None
    return scenarios.get_scenario


def _default_path_check() -> Callable[[dict[str, Any]], object] | None:
    try:
        from flight_sim.scene.targets import TargetPath
    except ImportError:
        return None
    return TargetPath.from_dict


def _check_tracker_config(tracker: TrackerSpec, trackers: Registry, source: str) -> None:
    """``tracker.config`` against the tracker's ``config_class`` (raises :class:`ConfigError`)."""
    from pvtpp.config import from_dict

    config_class = getattr(trackers.load(tracker.name), "config_class", None)
    if config_class is None:
        raise ConfigError(source, "tracker.config", f"tracker {tracker.name!r} takes no config")
    from_dict(config_class, tracker.config or {}, source, "tracker.config")


def validate_spec(
    spec: MissionSpec,
    source: str = "<spec>",
    *,
    trackers: Registry | None = None,
    predictors: Registry | None = None,
    profiles: Registry | None = None,
    scenario_check: Callable[[str], object] | Literal["default"] | None = "default",
    path_check: Callable[[dict[str, Any]], object] | Literal["default"] | None = "default",
) -> MissionSpec:
    """Check ids and overrides against what is installed; raise :class:`ConfigError` on the first problem.

    The registries default to the project's (``pvtpp.registries``); the scenario and target-path
    checks default to flight_sim's (skipped with a log line when flight_sim is not installed).
    """
    from pvtpp import registries

    trackers = registries.TRACKERS if trackers is None else trackers
    predictors = registries.PREDICTORS if predictors is None else predictors
    profiles = registries.LATENCY_PROFILES if profiles is None else profiles

    def check(key: str, fn: Callable[[], object]) -> None:
        try:
            fn()
        except (KeyError, ValueError, TypeError) as exc:
            raise ConfigError(source, key, str(exc)) from exc

    check("tracker.name", lambda: trackers.resolve(spec.tracker.name))
    if spec.tracker.config is not None:
        _check_tracker_config(spec.tracker, trackers, source)
    check("predictor.name", lambda: predictors.resolve(spec.predictor.name))
    lat = spec.latency_spec
    if lat.profile is not None and not lat.measured:
        check("latency.profile", lambda: profiles.resolve(lat.profile))
    for key, ckpt in (
        ("tracker.checkpoint", spec.tracker.checkpoint),
        ("predictor.checkpoint", spec.predictor.checkpoint),
    ):
        if ckpt is not None and not Path(ckpt).is_file():
            raise ConfigError(source, key, f"checkpoint file {str(ckpt)!r} does not exist")
    scen = _default_scenario_check() if scenario_check == "default" else scenario_check
    if scen is None:
        log.warning("flight_sim is not installed: scenario %r not checked", spec.scenario)
    else:
        check("scenario", lambda: scen(spec.scenario))
    if spec.target.path is not None:
        pcheck = _default_path_check() if path_check == "default" else path_check
        if pcheck is None:
            log.warning("flight_sim is not installed: target.path not checked")
        else:
            check("target.path", lambda: pcheck(spec.target.path))
    return spec
