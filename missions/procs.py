"""Process supervision for the mission runner: start children, notice crashes, stop them for sure.

Each child runs in its own process group (``start_new_session``), so stopping it also stops
anything it started; on Linux each child also gets ``PR_SET_PDEATHSIG`` so it dies with the
runner even if the runner itself is killed with SIGKILL. Stopping escalates SIGINT -> SIGTERM ->
SIGKILL with a timeout per step, each a wait on the child's exit (a pidfd on Linux, woken the moment
it exits; no sleep-and-poll). All signals go to process ids this module started, never by name.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import select
import signal
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from pvtpp.clock import Clock, MonotonicClock

__all__ = ["ChildExited", "ManagedProcess", "StopResult", "Supervisor", "wait_until"]

log = logging.getLogger(__name__)

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # runs in the child between fork and exec
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


@dataclass(frozen=True)
class StopResult:
    name: str
    pid: int
    returncode: int | None
    #: how it ended: "exited" (before stop was asked), "sigint", "sigterm" or "sigkill" (the signal that ended it)
    how: str
    #: it exited on its own, before the supervisor asked it to stop
    unexpected: bool


class ChildExited(RuntimeError):
    """A supervised child ended while the mission still needed it."""

    def __init__(self, name: str, returncode: int | None, log_tail: str) -> None:
        self.name = name
        self.returncode = returncode
        self.log_tail = log_tail
        super().__init__(f"{name} exited unexpectedly with code {returncode}; last output:\n{log_tail}")

    @property
    def last_line(self) -> str:
        """The child's own last word: the last non-blank line of its output, at most 300
        characters ("" when it printed nothing): why it could not go on (a port in use, a bad file)."""
        lines = [ln.strip() for ln in self.log_tail.splitlines() if ln.strip()]
        return lines[-1][:300] if lines else ""


class ManagedProcess:
    """One child process with its output in ``log_path``."""

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        log_path: Path,
        env: Mapping[str, str] | None = None,
        cwd: Path | None = None,
        fatal_markers: Sequence[str] = (),
    ) -> None:
        self.name = name
        #: output lines that mean the child has failed even if it has not exited (yet)
        self.fatal_markers = tuple(fatal_markers)
        self.argv = list(argv)
        self.log_path = Path(log_path)
        self.env = dict(env) if env is not None else None
        self.cwd = cwd
        self._popen: subprocess.Popen[bytes] | None = None
        self._pidfd: int | None = None
        self._log_scanned = 0  # bytes of the log already searched for the fatal markers
        self._fatal: str | None = None
        self._stopping = False
        self._unexpected: bool | None = None  # noted by begin_stop()
        self.result: StopResult | None = None

    def start(self) -> ManagedProcess:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "wb") as out:
            self._popen = subprocess.Popen(
                self.argv,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                env=self.env,
                cwd=self.cwd,
                start_new_session=True,
                preexec_fn=_die_with_parent,
            )
        if hasattr(os, "pidfd_open"):  # Linux >= 5.3: a file descriptor readable once the child exits
            with contextlib.suppress(OSError):
                self._pidfd = os.pidfd_open(self._popen.pid)
        log.info("started %s (pid %d): %s", self.name, self._popen.pid, " ".join(self.argv))
        return self

    def wait_exit(self, timeout_s: float) -> bool:
        """Wait until the child has exited (and reap it), at most ``timeout_s``; False on timeout."""
        if self._popen is None:
            raise RuntimeError(f"{self.name} was not started")
        if self._pidfd is None:
            try:
                self._popen.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                return False
            return True
        if self._popen.poll() is None:
            ready, _, _ = select.select([self._pidfd], [], [], max(timeout_s, 0.0))
            if not ready:
                return False
        self._popen.wait()  # it has exited: reaps it at once
        return True

    def _close_pidfd(self) -> None:
        if self._pidfd is not None:
            os.close(self._pidfd)
            self._pidfd = None

    @property
    def exit_fd(self) -> int | None:
        """The pidfd (readable once the child exited) while it runs and is not being stopped."""
        if self._stopping or self._popen is None or self._popen.returncode is not None:
            return None
        return self._pidfd

    @property
    def pid(self) -> int:
        if self._popen is None:
            raise RuntimeError(f"{self.name} was not started")
        return self._popen.pid

    def poll(self) -> int | None:
        return None if self._popen is None else self._popen.poll()

    @property
    def running(self) -> bool:
        return self._popen is not None and self._popen.poll() is None

    def exited_unexpectedly(self) -> bool:
        return self._popen is not None and not self._stopping and self._popen.poll() is not None

    def reported_fatal(self) -> str | None:
        """The first fatal marker found in the child's output, if any (each call reads only what the
        child wrote since the last one)."""
        if not self.fatal_markers or self._popen is None or self._stopping:
            return None
        if self._fatal is None:
            try:
                size = self.log_path.stat().st_size
            except OSError:
                return None
            if size > self._log_scanned:
                # start a marker's length early: a marker may straddle two reads
                start = max(0, self._log_scanned - max(len(m) for m in self.fatal_markers))
                with open(self.log_path, "rb") as f:
                    f.seek(start)
                    text = f.read(size - start).decode("utf-8", "replace")
                self._log_scanned = size
                self._fatal = next((m for m in self.fatal_markers if m in text), None)
        return self._fatal

    def log_tail(self, n_chars: int = 2000) -> str:
        try:
            data = self.log_path.read_bytes()
        except OSError:
            return ""
        return data[-n_chars:].decode("utf-8", "replace")

    def begin_stop(self) -> None:
        """Note now whether the child ended on its own (before anyone was stopped): a child that
        ends because another one was stopped first (the companion when the simulator leaves the
        lockstep) is then not reported as unexpected."""
        if self._popen is not None and self._unexpected is None:
            self._unexpected = self.exited_unexpectedly()
            self._stopping = True

    def _signal_group(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pid, sig)

    def stop(self, timeout_s: float = 10.0, grace_s: float = 0.0) -> StopResult:
        """SIGINT, then SIGTERM, then SIGKILL to the child's group, ``timeout_s`` for each step;
        first up to ``grace_s`` for the child to end on its own (a lockstep companion ends when the
        simulator closes its lockstep: interrupting it could cut its last tick short)."""
        if self.result is not None:
            return self.result
        if self._popen is None:
            raise RuntimeError(f"{self.name} was not started")
        unexpected = self.exited_unexpectedly() if self._unexpected is None else self._unexpected
        self._stopping = True
        how = "exited"
        if grace_s > 0 and self._popen.poll() is None:
            self.wait_exit(grace_s)
        if self._popen.poll() is None:
            for sig, name in (
                (signal.SIGINT, "sigint"),
                (signal.SIGTERM, "sigterm"),
                (signal.SIGKILL, "sigkill"),
            ):
                self._signal_group(sig)
                if self.wait_exit(timeout_s):
                    how = name
                    break
                log.warning("%s (pid %d) still running %.1f s after %s", self.name, self.pid, timeout_s, name)
            else:
                self._popen.wait()
                how = "sigkill"
        else:
            self._popen.wait()
        self._close_pidfd()
        # anything the child left behind in its group goes too
        self._signal_group(signal.SIGKILL)
        self.result = StopResult(self.name, self.pid, self._popen.returncode, how, unexpected)
        log.info("%s (pid %d) ended: code %s (%s)", self.name, self.pid, self._popen.returncode, how)
        return self.result


class Supervisor:
    """A set of children started in order and stopped in reverse order, also on errors and Ctrl-C."""

    def __init__(self, stop_timeout_s: float = 10.0) -> None:
        self.stop_timeout_s = stop_timeout_s
        self.children: list[ManagedProcess] = []

    def start(self, child: ManagedProcess) -> ManagedProcess:
        self.children.append(child)
        return child.start()

    def check(self) -> None:
        """Raise :class:`ChildExited` for the first child that ended on its own."""
        for child in self.children:
            if child.exited_unexpectedly():
                raise ChildExited(child.name, child.poll(), child.log_tail())
            if child.reported_fatal() is not None:
                raise ChildExited(child.name, child.poll(), child.log_tail())

    def exit_fds(self) -> list[int]:
        """The pidfds of the running children: a ``select`` on them wakes when one exits."""
        return [fd for fd in (c.exit_fd for c in self.children) if fd is not None]

    def expect_exits(self) -> None:
        """From now on a child may end by itself: a lockstep run's last tick went out, and the
        simulator leaves once it is answered, maybe before :meth:`stop_all` runs. Which children
        had already ended is noted now (those are reported unexpected); a later call changes
        nothing."""
        for child in self.children:
            child.begin_stop()

    def stop_all(
        self, reverse: bool = True, grace_s: float = 0.0, grace_first: bool = False
    ) -> list[StopResult]:
        """Stop every child (last started first, unless ``reverse`` is False); results in start
        order. Every child after the first stopped gets ``grace_s`` to end on its own first, the
        first too with ``grace_first``."""
        results: dict[int, StopResult] = {}
        order = list(enumerate(self.children))
        self.expect_exits()
        for n, (i, child) in enumerate(reversed(order) if reverse else order):
            try:
                results[i] = child.stop(self.stop_timeout_s, grace_s if n or grace_first else 0.0)
            except RuntimeError as exc:  # never started
                log.debug("%s", exc)
        return [results[i] for i in sorted(results)]

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()


def wait_until(predicate, timeout_s: float, clock: Clock | None = None, poll_s: float = 0.01) -> bool:
    """Poll ``predicate`` until true or ``timeout_s`` of ``clock`` time passed (supervision only)."""
    clock = clock or MonotonicClock()
    deadline = clock.now_s() + timeout_s
    while clock.now_s() < deadline:
        if predicate():
            return True
        clock.wait_until(clock.now_s() + poll_s)
    return bool(predicate())
