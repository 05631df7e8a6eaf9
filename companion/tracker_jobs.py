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
* emulated and deferred (lockstep, :meth:`TrackerWorker.defer`): the same computation on the
  caller's thread, put off until the lockstep tick is answered
  (:meth:`~companion.pipeline.TrackingPipeline.run_deferred`) or its result is asked for, whichever
  comes first: a result due at a later tick is computed while the simulator steps to that tick, in
  its own process. Nothing that answers the tick reads the tracker after the job starts (the
  result is not due yet), and every pipeline call that touches the tracker first runs a deferred
  job (:meth:`TrackerWorker.abandon` runs it, as the undeferred job ran), so the flight is the same
  bit for bit.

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

__all__ = ["DeferredRun", "TrackerJob", "TrackerWorker"]


class DeferredRun:
    """A job's computation put off on the caller's thread: :meth:`run` computes it once (later
    calls do nothing), :meth:`result` runs it if it has not run and returns what it gave (or
    raises the exception it raised, as a finished future's ``result`` would). A
    ``KeyboardInterrupt`` or ``SystemExit`` is not kept: it leaves :meth:`run` at once, as it left
    the undeferred job's start."""

    def __init__(self, run: Callable[[], tuple[Any, ...]]) -> None:
        self._run: Callable[[], tuple[Any, ...]] | None = run
        self._result: tuple[Any, ...] | None = None
        self._error: Exception | None = None

    @property
    def pending(self) -> bool:
        return self._run is not None

    def run(self) -> None:
        run, self._run = self._run, None
        if run is None:
            return
        try:
            self._result = run()
        except Exception as exc:  # kept for result(), as a future keeps it
            self._error = exc

    def done(self) -> bool:
        return not self.pending

    def result(self) -> tuple[Any, ...]:
        self.run()
        if self._error is not None:
            raise self._error
        assert self._result is not None
        return self._result


@dataclass
class TrackerJob:
    """One frame given to the tracker: when it started, when its result is (or became) available,
    and what it gave (filled in once collected)."""

    frame: Frame
    t_start_s: float
    t_done_s: float | None  # known at the start when emulated
    future: concurrent.futures.Future | DeferredRun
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
    def defer(run: Callable[[], tuple[Any, ...]]) -> DeferredRun:
        """``run`` to be computed on this thread later (see :class:`DeferredRun`)."""
        return DeferredRun(run)

    @staticmethod
    def abandon(job: TrackerJob) -> None:
        """Drop ``job``'s result; a job already running is waited for, so the caller may touch the
        tracker (init, search box) once this returns. A deferred one is computed first: the
        tracker's state is then what it would have been had the job run when it started."""
        if isinstance(job.future, DeferredRun):
            job.future.run()
        elif not job.future.cancel():
            concurrent.futures.wait([job.future])

    def close(self) -> None:
        if self._executor is not None:
            shutdown_cancelling(self._executor, wait=True)
            self._executor = None
