"""The tracker's jobs (:class:`TrackerJob`) and the thread that runs them in measured timing
(:class:`TrackerWorker`).

:class:`~companion.pipeline.TrackingPipeline` starts one job at a time: a track (or, while
re-acquiring, a re-detection) of one frame.

* measured: the job runs on the worker thread; its done time is read from the clock when the
  worker finishes;
* emulated: the job is computed at once, on the caller's thread (:meth:`TrackerWorker.run_now`),
  and its result becomes available at ``t_start + latency``. Running it on the worker instead, to
  overlap the tracker with the simulator in lockstep, was measured and dropped: the tracker's
  calls took ~50 % more CPU there (34 against 22 ms a frame in a zero-latency flight, the same
  numbers) and a 45 ms flight gained nothing.

Nothing touches the tracker while a job runs: :meth:`TrackerWorker.abandon` waits for a running
one.
"""

from __future__ import annotations

import concurrent.futures
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from companion.sources.base import Frame
from pvtpp.compat import shutdown_cancelling
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import Box, TrackerOutput

__all__ = ["TrackerJob", "TrackerWorker"]


@dataclass
class TrackerJob:
    """One frame given to the tracker: when it started, when its result is (or became) available,
    and what it gave (filled in once collected)."""

    frame: Frame
    t_start_s: float
    t_done_s: float | None  # known at the start when emulated
    future: concurrent.futures.Future
    output: TrackerOutput | None = None
    features: TrackerFeatures | None = None
    error: str = ""
    predictor_latency_s: float = 0.0
    #: a re-detection job: the box searched around and how wide (None: a normal track)
    search: tuple[Box, float] | None = None
    candidates: list[TrackerOutput] = field(default_factory=list)

    def take(self) -> float:
        """Wait for the worker's result, store it; returns the worker's done time (clock s)."""
        self.output, self.features, self.error, t_done = self.future.result()
        return float(t_done)


class TrackerWorker:
    """The thread the tracker runs on, one job at a time, in order (started on first use)."""

    def __init__(self) -> None:
        self._executor: concurrent.futures.ThreadPoolExecutor | None = None

    def submit(self, run: Callable[[], tuple[Any, ...]]) -> concurrent.futures.Future:
        if self._executor is None:
            self._executor = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="tracker")
        return self._executor.submit(run)

    @staticmethod
    def run_now(run: Callable[[], tuple[Any, ...]]) -> concurrent.futures.Future:
        """``run`` computed on this thread, as a finished future."""
        future: concurrent.futures.Future = concurrent.futures.Future()
        future.set_result(run())
        return future

    @staticmethod
    def abandon(job: TrackerJob) -> None:
        """Drop ``job``'s result; a job already running is waited for, so the caller may touch the
        tracker (init, search box) once this returns."""
        if not job.future.cancel():
            concurrent.futures.wait([job.future])

    def close(self) -> None:
        if self._executor is not None:
            shutdown_cancelling(self._executor, wait=True)
            self._executor = None
