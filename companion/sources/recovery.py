"""What the companion does when its camera fails: reopen it on a bounded back-off schedule.

:class:`SourceRecovery` wraps the owner's :class:`~companion.sources.base.FrameSource`:
:meth:`SourceRecovery.poll` returns the frames as the source's ``poll`` does, but a poll that
raises, or a live source that reports a :attr:`~companion.sources.base.FrameSource.failure`
(a read failed), is recorded instead of ending the loop. A :attr:`reopenable` source is then
reopened at ``t_fail + retry_s``, ``+ 2 retry_s``, ... (each wait doubling up to ``retry_max_s``;
times from the owner's injected clock, no randomness). After ``attempts`` failed reopenings in a
row, or at once for a source that cannot be reopened, :attr:`SourceRecovery.fatal` says why: the
owner holds and exits with a failure code. Each change is one :class:`SourceEvent` for the owner
to report (STATUSTEXT).

While the camera is down no frames arrive, so the frame watchdog of
:class:`~companion.safety.Supervisor` coasts and then holds the vehicle.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from companion.sources.base import Frame, FrameSource, SourceError

log = logging.getLogger(__name__)

__all__ = ["SourceEvent", "SourceRecovery"]


@dataclass(frozen=True)
class SourceEvent:
    """A change of the camera's health at ``t_s`` (owner's clock): ``text`` is for the GCS."""

    t_s: float
    kind: str  # failed / retry_failed / reopened / fatal
    text: str


class SourceRecovery:
    def __init__(self, retry_s: float = 0.5, retry_max_s: float = 8.0, attempts: int = 20) -> None:
        if not (0 < retry_s <= retry_max_s) or attempts < 1:
            raise ValueError(
                f"bad source back-off: retry_s {retry_s}, retry_max_s {retry_max_s}, attempts {attempts}"
            )
        self.retry_s = float(retry_s)
        self.retry_max_s = float(retry_max_s)
        self.attempts = int(attempts)
        self.failure: str | None = None  # why the source is down (None: it works)
        self.fatal: str | None = None  # why the companion must stop (None: keep going)
        self.failed_attempts = 0  # failed reopenings since the source went down
        self.n_failures = 0  # times the source went down
        self.t_next_retry_s: float | None = None
        self._wait_s = self.retry_s

    def poll(self, source: FrameSource, now_s: float) -> tuple[list[Frame], list[SourceEvent]]:
        """The frames that arrived, and what changed (the source failed, was reopened, gave up)."""
        events: list[SourceEvent] = []
        if self.fatal is not None:
            return [], events
        if self.failure is not None:
            self._maybe_reopen(source, now_s, events)
            if self.failure is not None:
                return [], events
        try:
            frames = source.poll()
        except Exception as exc:  # a backend's read error: the camera is down, the loop goes on
            self._fail(source, now_s, f"{type(exc).__name__}: {exc}", events)
            return [], events
        if source.failure is not None:
            self._fail(source, now_s, source.failure, events)
        return frames, events

    def _fail(self, source: FrameSource, now_s: float, why: str, events: list[SourceEvent]) -> None:
        self.failure = why
        self.n_failures += 1
        self.failed_attempts = 0
        self._wait_s = self.retry_s
        if not source.reopenable:
            self.fatal = f"camera failed ({why}) and cannot be reopened"
            log.error("%s", self.fatal)
            events.append(SourceEvent(now_s, "fatal", f"camera failed: {why}"))
            return
        self.t_next_retry_s = now_s + self._wait_s
        log.warning("camera failed at t=%.3f: %s; reopening in %.1f s", now_s, why, self._wait_s)
        events.append(SourceEvent(now_s, "failed", f"camera failed, retrying: {why}"))

    def _maybe_reopen(self, source: FrameSource, now_s: float, events: list[SourceEvent]) -> None:
        assert self.t_next_retry_s is not None
        if now_s < self.t_next_retry_s - 1e-9:
            return
        try:
            source.reopen()
        except SourceError as exc:
            self.failed_attempts += 1
            if self.failed_attempts >= self.attempts:
                self.fatal = f"camera not back after {self.failed_attempts} reopenings: {exc}"
                log.error("%s", self.fatal)
                events.append(
                    SourceEvent(now_s, "fatal", f"camera lost: {self.failed_attempts} retries failed")
                )
                return
            self._wait_s = min(2.0 * self._wait_s, self.retry_max_s)
            self.t_next_retry_s = now_s + self._wait_s
            log.warning(
                "camera reopening %d failed: %s; next in %.1f s", self.failed_attempts, exc, self._wait_s
            )
            if self.failed_attempts == 1:
                events.append(SourceEvent(now_s, "retry_failed", "camera still down, retrying"))
            return
        log.info("camera reopened at t=%.3f after %d failed attempts", now_s, self.failed_attempts)
        self.failure = None
        self.t_next_retry_s = None
        events.append(SourceEvent(now_s, "reopened", "camera reopened"))
