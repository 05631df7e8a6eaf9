"""The latest-frame rule, one implementation for the bench runner and the companion pipeline.

*The tracker takes the newest frame when it becomes free; the frames it missed are skipped.*

:func:`pick_newest` applies the rule to the frames not yet processed (their capture times, in
capture order): the tracker starts at ``max(free_at, first capture)`` -- when it is free and a frame
exists -- and takes the newest frame captured by then; the older ones are skipped. The bench runner
(:class:`pvtpp.bench.runner.OnlineRunner`, integer ns on a :class:`FrameGrid`) and the companion
(:class:`companion.pipeline.TrackingPipeline`, clock seconds of the frames that arrived) both call it.

:class:`FrameGrid` is world time in exact integer nanoseconds: frame ``f`` is shown at
``ceil(f / fps)`` s, and the newest frame at ``t`` is ``floor(t * fps)``.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Generic, TypeVar

__all__ = ["NS", "FrameGrid", "Pick", "pick_newest"]

NS = 1_000_000_000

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


class _GridTimes(Sequence[int]):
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
