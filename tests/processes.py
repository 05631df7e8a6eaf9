"""A test's child process: stopped with SIGINT as a user would, never left running."""

from __future__ import annotations

import signal
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["interrupt", "reaped"]


@contextmanager
def reaped(proc: subprocess.Popen) -> Iterator[subprocess.Popen]:
    """``proc``, killed and waited for on the way out if it still runs (a failed assertion or a
    timeout leaves no child behind)."""
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def interrupt(proc: subprocess.Popen, timeout_s: float) -> tuple[str, str]:
    """Ctrl-C: SIGINT, then the rest of its stdout and stderr once it exits (``subprocess.
    TimeoutExpired`` if it outlives ``timeout_s``)."""
    proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=timeout_s)
