"""Clocks: the only place in the project that reads wall time.

Components take a :class:`Clock`; they never call ``time.time()`` themselves. Real runs use
:class:`MonotonicClock`; lockstep runs use :class:`VirtualClock`, which stores integer nanoseconds
(no float drift over long runs) and moves only when its owner advances it.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol, runtime_checkable

from pvtpp.fieldchecks import at_least

__all__ = ["Clock", "MonotonicClock", "VirtualClock"]

NS_PER_S = 1_000_000_000


@runtime_checkable
class Clock(Protocol):
    def now_s(self) -> float:
        """Seconds since the clock's epoch (monotonic, never goes back)."""
        ...

    def now_ns(self) -> int:
        """Integer nanoseconds since the clock's epoch."""
        ...

    def wait_until(self, t_s: float, timeout_s: float | None = None) -> bool:
        """Block until ``now_s() >= t_s``; return False if ``timeout_s`` (wall seconds) ran out first."""
        ...


class MonotonicClock:
    """Wall-clock time from ``time.monotonic_ns``, counted from the moment the clock was made."""

    def __init__(self) -> None:
        self._t0_ns = time.monotonic_ns()

    def now_ns(self) -> int:
        return time.monotonic_ns() - self._t0_ns

    def now_s(self) -> float:
        return self.now_ns() / NS_PER_S

    def wait_until(self, t_s: float, timeout_s: float | None = None) -> bool:
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            remaining = t_s - self.now_s()
            if remaining <= 0:
                return True
            if deadline is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                remaining = min(remaining, left)
            time.sleep(remaining)


class VirtualClock:
    """A clock that only moves when told to (``advance`` / ``set``), safe across threads.

    ``wait_until`` blocks the caller until another thread advances the clock far enough; the
    timeout is in wall seconds and exists only so that a stalled run fails instead of hanging.
    """

    def __init__(self, start_ns: int = 0) -> None:
        at_least("start_ns", start_ns, 0)
        self._ns = int(start_ns)
        self._cond = threading.Condition()

    def now_ns(self) -> int:
        with self._cond:
            return self._ns

    def now_s(self) -> float:
        return self.now_ns() / NS_PER_S

    def advance_ns(self, dt_ns: int) -> int:
        if dt_ns < 0:
            raise ValueError(f"a virtual clock cannot go back (dt_ns={dt_ns})")
        with self._cond:
            self._ns += int(dt_ns)
            self._cond.notify_all()
            return self._ns

    def advance_s(self, dt_s: float) -> int:
        return self.advance_ns(round(dt_s * NS_PER_S))

    def set_ns(self, t_ns: int) -> None:
        with self._cond:
            if t_ns < self._ns:
                raise ValueError(f"a virtual clock cannot go back (from {self._ns} ns to {t_ns} ns)")
            self._ns = int(t_ns)
            self._cond.notify_all()

    def set_s(self, t_s: float) -> None:
        self.set_ns(round(t_s * NS_PER_S))

    def wait_until(self, t_s: float, timeout_s: float | None = None) -> bool:
        target_ns = round(t_s * NS_PER_S)
        with self._cond:
            return self._cond.wait_for(lambda: self._ns >= target_ns, timeout=timeout_s)
