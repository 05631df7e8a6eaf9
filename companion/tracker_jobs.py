"""The tracker's jobs and the one thread that runs them (:class:`TrackerWorker`).

:class:`~companion.pipeline.TrackingPipeline` starts one job at a time: a track (or, while
re-acquiring, a re-detection) of one frame. Both timing modes run it on the worker thread:

* measured: the job's done time is read from the clock when the worker finishes;
* emulated: the done time is known at the start (``t_start + latency``); the result is waited for
  only when it is due, so in lockstep the tracker computes while the simulator renders and steps
  to that time (the two processes overlap on two cores). The result is the same as computing it
  at once: the job reads nothing that changes before it is due (the frame, the tracker, the search
  hint taken at the start), and nothing touches the tracker while a job runs (:meth:`abandon`
  waits for a running one).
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
    def abandon(job: TrackerJob) -> None:
        """Drop ``job``'s result; a job already running is waited for, so the caller may touch the
        tracker (init, search box) once this returns."""
        if not job.future.cancel():
            concurrent.futures.wait([job.future])

    def close(self) -> None:
        if self._executor is not None:
            shutdown_cancelling(self._executor, wait=True)
            self._executor = None
