"""The arrival count of a source fed by a thread (an MJPEG read loop, a zenoh subscriber): how
many payloads arrived so far, and a wait on it, for :meth:`FrameSource.n_arrived` and
:meth:`FrameSource.wait_arrived` (lockstep counts what was sent against what arrived).

The source queues each payload under :attr:`ArrivalCounter.cond` (re-entrant) and counts it with
:meth:`ArrivalCounter.arrived`, so a reader never sees a count ahead of its queue.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

__all__ = ["ArrivalCounter"]


class ArrivalCounter:
    """Payloads arrived so far (decodable or not) and the waits on them (wall time)."""

    def __init__(self) -> None:
        #: guards the count and whatever the source queues with it (an RLock: taken again inside)
        self.cond = threading.Condition(threading.RLock())
        self._n = 0

    @property
    def n(self) -> int:
        with self.cond:
            return self._n

    def arrived(self) -> None:
        """One more payload: the waiters wake."""
        with self.cond:
            self._n += 1
            self.cond.notify_all()

    def wake(self) -> None:
        """Wake the waiters without an arrival (their end condition may have changed)."""
        with self.cond:
            self.cond.notify_all()

    def wait(self, n: int, timeout_s: float, ended: Callable[[], bool] | None = None) -> bool:
        """Block until ``n`` payloads have arrived in all, ``ended()`` (checked under the lock at
        each wake) is true, or ``timeout_s`` passes; True when ``n`` have arrived."""
        with self.cond:
            self.cond.wait_for(lambda: self._n >= n or (ended is not None and ended()), timeout=timeout_s)
            return self._n >= n
