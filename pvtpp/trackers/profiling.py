"""Measure a tracker (and optionally a predictor) on this machine and turn it into a latency profile.

``pvtpp profile siamrpn-tiny --predictor ID --out my-box.yaml`` runs the tracker on a synthetic
aerial sequence at the requested resolution, times ``init`` and every ``track`` call (and the
predictor's ``update`` + ``predict`` per frame) with an injected clock, and writes a
:class:`pvtpp.bench.latency.LatencyProfile` YAML file that the benchmark and the companion can
replay anywhere (``--latency my-box.yaml``).
"""

from __future__ import annotations

import os
import platform
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pvtpp.clock import Clock
from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.types import TrackResult

__all__ = ["Measurement", "machine_name", "measure", "to_profile"]


@dataclass(frozen=True)
class Measurement:
    init_ms: float
    track_ms: list[float]
    predictor_ms: list[float]  # empty when no predictor was measured


def machine_name() -> str:
    """A short description of this machine, used as the profile's platform."""
    return f"{platform.system().lower()}-{platform.machine()}-{os.cpu_count()}cpu"


def measure(
    tracker: Any,
    clock: Clock,
    n_frames: int = 60,
    width_px: int = 640,
    height_px: int = 480,
    seed: int = 0,
    predictor: Any | None = None,
    fps: float = 30.0,
) -> Measurement:
    """Time ``tracker`` (and ``predictor``, a :class:`pvtpp.predictors.base.Predictor`) per frame."""
    if n_frames < 2:
        raise ValueError(f"profiling needs at least 2 frames, got {n_frames}")
    seq = generate_sequence(seed, AerialConfig(width_px=width_px, height_px=height_px, n_frames=n_frames))
    t0 = clock.now_s()
    tracker.init(seq.frames[0], seq.boxes[0])
    init_ms = (clock.now_s() - t0) * 1000.0
    if predictor is not None:
        predictor.reset(seq.boxes[0], 0, (width_px, height_px))
    track_ms, pred_ms = [], []
    for i, frame in enumerate(seq.frames[1:], start=1):
        t0 = clock.now_s()
        out = tracker.track(frame)
        t1 = clock.now_s()
        track_ms.append((t1 - t0) * 1000.0)
        if predictor is not None:
            res = TrackResult(i, out.box, out.score, i / fps, i / fps + (t1 - t0))
            t2 = clock.now_s()
            predictor.update(res, tracker.features())
            predictor.predict([i + 1.0, i + 2.0, i + 3.0])
            pred_ms.append((clock.now_s() - t2) * 1000.0)
    return Measurement(init_ms, track_ms, pred_ms)


def to_profile(
    m: Measurement, id: str, model: str, platform_name: str, kind: str = "trace", description: str = ""
) -> Any:
    """A :class:`LatencyProfile` from a measurement: ``trace`` replays the calls, ``normal`` fits them."""
    from pvtpp.bench.latency import LatencyProfile, LatencySpec

    def spec(values: list[float]) -> Any:
        if not values:
            return LatencySpec.fixed(0.0)
        if kind == "trace":
            return LatencySpec.trace([round(v, 3) for v in values])
        if kind == "normal":
            arr = np.asarray(values)
            return LatencySpec(
                kind="normal",
                mean_ms=float(arr.mean()),
                std_ms=float(arr.std()),
                min_ms=float(arr.min()),
                max_ms=float(arr.max()),
            )
        raise ValueError(f"profile kind must be 'trace' or 'normal', got {kind!r}")

    track = m.track_ms
    desc = description or (
        f"{model} measured on {platform_name}: track median {np.median(track):.1f} ms, "
        f"p90 {np.percentile(track, 90):.1f} ms over {len(track)} frames"
        + (f"; predictor median {np.median(m.predictor_ms):.2f} ms" if m.predictor_ms else "")
    )
    return LatencyProfile(
        id=id,
        description=desc,
        platform=platform_name,
        model=model,
        init=LatencySpec.fixed(round(m.init_ms, 3)),
        track=spec(track),
        predictor=spec(m.predictor_ms),
    )


def build_predictor(name: str, fps: float, **kw: Any) -> Any:
    """The registered predictor ``name`` at ``fps`` (other keywords to its factory: ``config=``)."""
    from pvtpp.registries import PREDICTORS

    factory: Callable[..., Any] = PREDICTORS.load(name)
    return factory(fps=fps, **kw)
