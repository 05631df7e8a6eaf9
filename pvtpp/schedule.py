"""The latest-frame rule, one implementation for the bench runner and the companion pipeline.

*The tracker takes the newest frame when it becomes free; the frames it missed are skipped;
after each result, forecasts are made for the frames up to the horizon.*

:func:`pick_newest` applies the rule to the frames not yet processed (their capture times, in
capture order): the tracker starts at ``max(free_at, first capture)`` -- when it is free and a frame
exists -- and takes the newest frame captured by then; the older ones are skipped. The bench runner
(:class:`pvtpp.bench.runner.OnlineRunner`, integer ns on a :class:`FrameGrid`) and the companion
(:class:`companion.pipeline.TrackingPipeline`, clock seconds of the frames that arrived) both call it.

:func:`forecast_horizon` is how many frames the forecasts made after one result cover, and
:func:`forecast_targets` which ones; the bench runner and the companion's flight log both use them.

:class:`FrameGrid` is world time in exact integer nanoseconds: frame ``f`` is shown at
``ceil(f / fps)`` s, and the newest frame at ``t`` is ``floor(t * fps)``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Generic, TypeVar

__all__ = [
    "MIN_FORECAST_FRAMES",
    "NS",
    "FrameGrid",
    "Pick",
    "forecast_horizon",
    "forecast_targets",
    "pick_newest",
]

NS = 1_000_000_000
#: fewest frames the forecasts after one tracker result cover
MIN_FORECAST_FRAMES = 3

T = TypeVar("T", int, float)


class FrameGrid:
    """Frame times of a fixed frame rate in integer ns (``fps`` as an exact fraction)."""

    def __init__(self, fps: float) -> None:
        fr = Fraction(fps).limit_denominator(1_000_000)
        if fr <= 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.fps = fps
        self._num, self._den = fr.numerator, fr.denominator

    def frame_time_ns(self, f: int) -> int:
        """When frame ``f`` is shown: ``ceil(f / fps)`` in ns."""
        return -((-f * NS * self._den) // self._num)

    def newest_frame(self, t_ns: int) -> int:
        """The newest frame shown at ``t_ns``: ``floor(t * fps)``."""
        return (t_ns * self._num) // (NS * self._den)

    def times_ns(self, start: int, stop: int) -> _GridTimes:
        """The show times of frames ``start … stop - 1`` as a sequence (computed on access)."""
        return _GridTimes(self, start, max(start, stop))


class _GridTimes(Sequence):  # of int (Sequence[int] is not subscriptable at run time on 3.8)
    def __init__(self, grid: FrameGrid, start: int, stop: int) -> None:
        self._grid, self._start, self._len = grid, start, stop - start

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(self._len))]
        if not 0 <= i < self._len:
            raise IndexError(i)
        return self._grid.frame_time_ns(self._start + i)


@dataclass(frozen=True)
class Pick(Generic[T]):
    """The tracker's next job: the position of its frame among the pending ones, and its start."""

    index: int
    t_start: T

    @property
    def skipped(self) -> int:
        """Pending frames older than the one taken: never processed."""
        return self.index


def pick_newest(
    capture_times: Sequence[T],
    free_at: T,
    *,
    now: T | None = None,
    end: T | None = None,
    tolerance: T | None = None,
) -> Pick[T] | None:
    """When the tracker, free from ``free_at``, starts next, and which pending frame it takes.

    ``capture_times``: the frames not yet processed, in capture order. The start is
    ``max(free_at, capture_times[0])``; the frame is the newest captured by then (``tolerance``:
    a capture that late still counts); the older pending frames are skipped.

    None when nothing is pending, when the start would be after ``now`` (not yet: ask again later),
    or at or after ``end`` (no frame is shown any more: the sequence is over).
    """
    if not capture_times:
        return None
    t_start = max(free_at, capture_times[0])
    if now is not None and t_start > now:
        return None
    if end is not None and t_start >= end:
        return None
    limit = t_start if tolerance is None else t_start + tolerance
    return Pick(bisect.bisect_right(capture_times, limit) - 1, t_start)


def forecast_horizon(latency_frames: float, max_frames: int | None = None) -> int:
    """How many frames the forecasts made after one tracker result cover.

    Through the frame shown when the next result arrives if it takes as long as this one
    (``latency_frames``: this result's latency in frames, predictor cost included), +1 for the
    current frame: ``ceil(latency_frames) + 2``, at least :data:`MIN_FORECAST_FRAMES`, at most
    ``max_frames`` when given. A latency that is not finite or negative gives the minimum.
    """
    if math.isfinite(latency_frames) and latency_frames >= 0:
        n = max(MIN_FORECAST_FRAMES, math.ceil(latency_frames - 1e-6) + 2)
    else:
        n = MIN_FORECAST_FRAMES
    return n if max_frames is None else min(n, max_frames)


def forecast_targets(
    processed_frame: int,
    first_frame: int,
    latency_frames: float,
    *,
    max_frames: int | None = None,
    last_frame: int | None = None,
) -> list[int]:
    """The frames to forecast after the result for ``processed_frame``: from ``first_frame`` (the
    frame shown when the forecasts are ready; never the processed frame or an older one), for
    :func:`forecast_horizon` frames, not past ``last_frame`` (a sequence's end) when given."""
    lo = max(processed_frame + 1, first_frame)
    hi = lo + forecast_horizon(latency_frames, max_frames) - 1
    if last_frame is not None:
        hi = min(hi, last_frame)
    return list(range(lo, hi + 1))
