"""What the ground station's waits sleep on: file descriptors that become readable when something
it waits for may have arrived (no sleep-and-poll).

* :class:`Doorbell`: a self-pipe another thread rings (the recorder's zenoh callbacks, on each
  ground truth and frame header);
* the GCS links' UDP sockets (a MAVLink datagram came in);
* the children's pidfds (a child exited: :meth:`~missions.procs.Supervisor.check` raises).

:class:`Waker` waits on all of them with one ``select``; the caller then looks at its predicate
again. Spurious wake-ups are harmless: every wait re-checks what it waits for.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
from collections.abc import Callable, Iterable

__all__ = ["Doorbell", "Waker"]


class Doorbell:
    """A self-pipe: :meth:`ring` from any thread, wait for it with ``select`` on :meth:`fileno`."""

    def __init__(self) -> None:
        self._r, self._w = os.pipe()
        os.set_blocking(self._r, False)
        os.set_blocking(self._w, False)
        self._lock = threading.Lock()  # ring vs close: never write to a descriptor number reused
        self._closed = False
        self.rings = 0

    def fileno(self) -> int:
        return self._r

    def ring(self) -> None:
        with self._lock:
            if self._closed:
                return
            self.rings += 1
            with contextlib.suppress(BlockingIOError):  # the pipe is full: it is rung already
                os.write(self._w, b"\0")

    def drain(self) -> None:
        """Forget the rings so far (call before looking at the state they announce)."""
        with contextlib.suppress(BlockingIOError, OSError):
            while os.read(self._r, 4096):
                pass

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            os.close(self._r)
            os.close(self._w)


class Waker:
    """One ``select`` over the doorbells and the descriptors ``fds()`` lists at each wait (sockets
    and pidfds: the set of live children changes)."""

    def __init__(self, doorbells: Iterable[Doorbell] = (), fds: Callable[[], list[int]] = list) -> None:
        self.doorbells = list(doorbells)
        self._fds = fds

    def drain(self) -> None:
        for bell in self.doorbells:
            bell.drain()

    def wait(self, timeout_s: float) -> set[int]:
        """Block until a descriptor is readable or ``timeout_s`` (wall seconds, a bound only)
        passed; the readable descriptors (empty: the bound ran out). Drain the doorbells *before* looking at the state again (see
        :meth:`drain`), so that a ring between the look and the next wait is not lost."""
        fds = [b.fileno() for b in self.doorbells] + self._fds()
        ready, _, _ = select.select(fds, [], [], max(timeout_s, 0.0))
        return set(ready)
