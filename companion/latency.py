"""The tracker's per-frame latency in an emulated flight: a fixed value or a bench profile's draws.

:func:`resolve_latency` turns ``tracking.latency`` into the model
:class:`~companion.pipeline.TrackingPipeline` emulates (None: measured on the clock). Re-exported by
:mod:`companion.pipeline`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from pvtpp.fieldchecks import require_non_negative

__all__ = ["FixedLatency", "LatencyModel", "ProfileLatency", "resolve_latency"]


@runtime_checkable
class LatencyModel(Protocol):
    """Per-frame emulated tracker latency in seconds (deterministic for a given seed)."""

    def sample_s(self, frame_index: int) -> float: ...


@dataclass(frozen=True)
class FixedLatency:
    latency_s: float

    def __post_init__(self) -> None:
        require_non_negative(self, "latency_s", where="latency")

    def sample_s(self, frame_index: int) -> float:
        return self.latency_s


class ProfileLatency:
    """A bench :class:`~pvtpp.bench.latency.LatencyProfile` drawn with the run's seed.

    ``sample_s`` gives the tracker's per-frame latency (the profile's ``track`` stream, in frame
    order); ``predictor_sample_s`` the predictor step's cost (its ``predictor`` stream).
    """

    def __init__(self, profile, seed: int = 0) -> None:
        self.profile = profile
        self._sampler = profile.sampler(seed)

    def sample_s(self, frame_index: int) -> float:
        return self._sampler.track_s()

    def predictor_sample_s(self) -> float:
        return self._sampler.predictor_s()


def resolve_latency(spec: str, seed: int = 0) -> LatencyModel | None:
    """``"measured"`` -> None (measure on the clock); a fixed latency (``"45ms"``, also spelled
    ``"fixed:45"``: :func:`pvtpp.bench.latency.parse_fixed_ms`) -> :class:`FixedLatency`; anything
    else goes to :func:`pvtpp.bench.latency.resolve_profile` (a LATENCY_PROFILES id such as
    ``xavier-siamrpn-mobile``, or a profile YAML), sampled with ``seed``."""
    from pvtpp.bench.latency import parse_fixed_ms, resolve_profile

    s = spec.strip()
    if s == "measured":
        return None
    ms = parse_fixed_ms(s)
    if ms is not None:
        return FixedLatency(ms / 1000.0)
    return ProfileLatency(resolve_profile(s), seed)
