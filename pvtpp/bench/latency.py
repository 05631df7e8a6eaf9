"""Latency profiles: how long the tracker (and the predictor) take per frame on a platform.

A :class:`LatencyProfile` names a platform and a model and gives three per-call latency models:
``init`` (frame 0), ``track`` (every later frame) and ``predictor`` (one predictor step, added to
the timeline when a predictor runs). Each :class:`LatencySpec` is one of

* ``fixed``: ``ms`` every call;
* ``normal`` / ``lognormal`` / ``uniform``: a distribution (``mean_ms``, ``std_ms``; uniform uses
  ``min_ms``..``max_ms``), clipped to ``[min_ms, max_ms]``, drawn from a numpy Generator seeded
  through :meth:`LatencyProfile.sampler`;
* ``trace``: a recorded per-call runtime list ``trace_ms`` (e.g. an official raw pickle's
  ``runtime``), replayed in order and cycled when it runs out.

Profiles load from YAML (see ``docs/benchmark.md``) with :func:`load_profile`; the built-ins for a
Jetson AGX Xavier (paper figures) are registered in ``pvtpp.registries.LATENCY_PROFILES``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from pvtpp.config import load_config, to_dict

__all__ = [
    "LatencyProfile",
    "LatencySampler",
    "LatencySpec",
    "load_profile",
    "parse_fixed_ms",
    "profile_from_runtime",
    "resolve_profile",
    "save_profile",
]

Kind = Literal["fixed", "normal", "lognormal", "uniform", "trace"]


@dataclass(frozen=True)
class LatencySpec:
    kind: Kind = "fixed"
    ms: float = 0.0
    mean_ms: float = 0.0
    std_ms: float = 0.0
    min_ms: float = 0.0
    max_ms: float = float("inf")
    trace_ms: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.kind == "fixed" and not self.ms >= 0:
            raise ValueError(f"fixed latency must be >= 0 ms, got {self.ms}")
        if self.kind in ("normal", "lognormal") and (not self.mean_ms > 0 or not self.std_ms >= 0):
            raise ValueError(f"{self.kind} latency needs mean_ms > 0 and std_ms >= 0")
        if self.kind == "uniform" and not (0 <= self.min_ms <= self.max_ms < float("inf")):
            raise ValueError("uniform latency needs 0 <= min_ms <= max_ms < inf")
        if self.kind == "trace":
            if not self.trace_ms:
                raise ValueError("trace latency needs a non-empty trace_ms list")
            arr = np.asarray(self.trace_ms, dtype=np.float64)
            if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                bad = int(np.flatnonzero(~np.isfinite(arr) | (arr < 0))[0])
                raise ValueError(f"trace_ms[{bad}] = {self.trace_ms[bad]!r} is not a duration")
        if self.min_ms < 0 or self.max_ms < self.min_ms:
            raise ValueError("need 0 <= min_ms <= max_ms")

    @classmethod
    def fixed(cls, ms: float) -> LatencySpec:
        return cls(kind="fixed", ms=float(ms))

    @classmethod
    def normal(cls, mean_ms: float, std_ms: float, min_ms: float = 0.0) -> LatencySpec:
        return cls(kind="normal", mean_ms=float(mean_ms), std_ms=float(std_ms), min_ms=float(min_ms))

    @classmethod
    def trace(cls, trace_ms: Sequence[float]) -> LatencySpec:
        return cls(kind="trace", trace_ms=[float(v) for v in trace_ms])

    @property
    def nominal_ms(self) -> float:
        """A typical value (mean), for reports."""
        if self.kind == "fixed":
            return self.ms
        if self.kind == "trace":
            return float(np.mean(self.trace_ms))
        if self.kind == "uniform":
            return (self.min_ms + self.max_ms) / 2
        return self.mean_ms


@dataclass(frozen=True)
class LatencyProfile:
    id: str = ""
    description: str = ""
    platform: str = ""
    model: str = ""
    init: LatencySpec | None = None  # None: same as track
    track: LatencySpec = field(default_factory=LatencySpec)
    predictor: LatencySpec = field(default_factory=LatencySpec)

    def sampler(self, seed: int | Sequence[int] = 0) -> LatencySampler:
        return LatencySampler(self, seed)


class _Stream:
    def __init__(self, spec: LatencySpec, rng: np.random.Generator) -> None:
        self.spec = spec
        self.rng = rng
        self.calls = 0

    def next_s(self) -> float:
        s = self.spec
        k = self.calls
        self.calls += 1
        if s.kind == "fixed":
            ms = s.ms
        elif s.kind == "trace":
            ms = s.trace_ms[k % len(s.trace_ms)]
        elif s.kind == "normal":
            ms = self.rng.normal(s.mean_ms, s.std_ms)
        elif s.kind == "lognormal":
            var = np.log1p((s.std_ms / s.mean_ms) ** 2)
            ms = self.rng.lognormal(np.log(s.mean_ms) - var / 2, np.sqrt(var))
        else:
            ms = self.rng.uniform(s.min_ms, s.max_ms)
        return float(min(max(ms, s.min_ms), s.max_ms)) / 1000.0


class LatencySampler:
    """Draws per-call latencies (seconds) for one run; independent streams per role, seeded."""

    def __init__(self, profile: LatencyProfile, seed: int | Sequence[int] = 0) -> None:
        self.profile = profile
        base = [int(seed)] if isinstance(seed, (int, np.integer)) else [int(v) for v in seed]
        init = profile.init if profile.init is not None else profile.track
        self._init = _Stream(init, np.random.default_rng([*base, 0]))
        self._track = _Stream(profile.track, np.random.default_rng([*base, 1]))
        self._pred = _Stream(profile.predictor, np.random.default_rng([*base, 2]))

    def init_s(self) -> float:
        return self._init.next_s()

    def track_s(self) -> float:
        return self._track.next_s()

    def predictor_s(self) -> float:
        return self._pred.next_s()


def load_profile(path: str | Path, overrides: Sequence[str] = ()) -> LatencyProfile:
    """A profile from a YAML file (unknown keys rejected with the file and key named)."""
    prof = load_config(LatencyProfile, path, overrides)
    if not prof.id:
        prof = replace(prof, id=Path(path).stem)
    return prof


def save_profile(profile: LatencyProfile, path: str | Path) -> Path:
    import yaml

    path = Path(path)
    data = to_dict(profile)
    for role in ("init", "track", "predictor"):
        spec = data.get(role)
        if spec is not None:
            default = to_dict(LatencySpec())
            data[role] = {k: v for k, v in spec.items() if k == "kind" or v != default[k]}
    if data["init"] is None:
        del data["init"]
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def profile_from_runtime(
    runtime_s: Sequence[float], id: str = "trace", predictor_ms: float = 0.0, description: str = ""
) -> LatencyProfile:
    """A trace profile from a recorded ``runtime`` list (seconds): entry 0 is init, the rest track."""
    rt = [float(v) * 1000.0 for v in runtime_s]
    if len(rt) < 2:
        raise ValueError("a runtime trace needs at least 2 entries (init + one track call)")
    return LatencyProfile(
        id=id,
        description=description or f"recorded trace of {len(rt)} calls",
        init=LatencySpec.trace(rt[:1]),
        track=LatencySpec.trace(rt[1:]),
        predictor=LatencySpec.fixed(predictor_ms),
    )


def parse_fixed_ms(spec: str) -> float | None:
    """The one syntax for a fixed latency: its milliseconds, or None when ``spec`` is not one.

    ``<ms>ms`` (``45ms``, ``12.5ms``) is the documented form (the companion's ``tracking.latency``,
    the missions' ``--latency`` sweeps); ``fixed:<ms>`` (``fixed:45``) means the same and stays
    accepted because the benchmark docs and command lines use it. Anything else (a profile id such
    as ``fixed-10ms-v1``, a YAML file, ``trace:...``) is not a fixed latency: None. ``fixed:``
    followed by no number is an error (ValueError naming the value). The value is not range-checked
    here; the latency it builds is.
    """
    if spec.startswith("fixed:"):
        try:
            return float(spec.split(":", 1)[1])
        except ValueError:
            raise ValueError(f"latency {spec!r}: expected fixed:<milliseconds>") from None
    if spec.endswith("ms"):
        try:
            return float(spec[:-2])
        except ValueError:
            return None
    return None


def resolve_profile(name: str) -> LatencyProfile:
    """A registered profile id (``xavier-siamrpn-mobile``), a YAML file, a fixed latency
    (``45ms`` or ``fixed:45``, :func:`parse_fixed_ms`), or ``trace:<raw file>`` (the per-frame
    runtimes of an official pickle or a ``.jsonl`` raw file)."""
    from pvtpp.registries import LATENCY_PROFILES

    ms = parse_fixed_ms(name)
    if ms is not None:
        return LatencyProfile(id=f"fixed-{ms:g}ms", track=LatencySpec.fixed(ms))
    if name.startswith("trace:"):
        from pvtpp.bench.rawio import read_raw

        raw = read_raw(name.split(":", 1)[1])
        return profile_from_runtime(
            raw.runtime_s, id=f"trace-{raw.video}", description=f"runtime trace of {raw.source}"
        )
    p = Path(name)
    if p.suffix in (".yaml", ".yml"):
        return load_profile(p)
    obj = LATENCY_PROFILES.load(name)
    if not isinstance(obj, LatencyProfile):
        raise TypeError(
            f"latency profile {name!r} is registered as {type(obj).__name__}, not a LatencyProfile"
        )
    return obj


def _xavier(id: str, model: str, track_ms: float, description: str) -> LatencyProfile:
    # per-frame jitter of ~5 % of the mean, floored at half the mean; the P_MV step costs ~5 ms
    return LatencyProfile(
        id=id,
        description=description,
        platform="jetson-agx-xavier",
        model=model,
        init=LatencySpec.fixed(track_ms),
        track=LatencySpec(kind="normal", mean_ms=track_ms, std_ms=0.05 * track_ms, min_ms=track_ms / 2),
        predictor=LatencySpec.fixed(5.0),
    )


#: Jetson AGX Xavier figures from the PVT++ paper (~45 / ~71 / ~166 ms per frame, ~5 ms P_MV)
XAVIER_SIAMRPN_MOBILE = _xavier(
    "xavier-siamrpn-mobile-v1",
    "siamrpn++-mobilev2",
    45.0,
    "SiamRPN++ MobileNetV2 on Jetson AGX Xavier, ~45 ms",
)
XAVIER_SIAMMASK = _xavier("xavier-siammask-v1", "siammask-r50", 71.0, "SiamMask on Jetson AGX Xavier, ~71 ms")
XAVIER_SIAMRPN_R50 = _xavier(
    "xavier-siamrpn-r50-v1", "siamrpn++-r50", 166.0, "SiamRPN++ ResNet50 on Jetson AGX Xavier, ~166 ms"
)
#: no latency at all: the offline (OPE) upper bound
IDEAL = LatencyProfile(id="ideal-v1", description="zero latency (offline upper bound)", platform="any")
#: a tracker faster than the frame rate (10 ms per frame): every frame processed
FAST_10MS = LatencyProfile(
    id="fixed-10ms-v1",
    description="10 ms per frame, faster than 30 fps",
    platform="any",
    track=LatencySpec.fixed(10.0),
    predictor=LatencySpec.fixed(1.0),
)
