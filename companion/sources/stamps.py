"""Capture stamps on the companion's clock, for every source (and for telemetry time stamps).

* :class:`CaptureSync` maps a sender's times (a frame header's capture time, an autopilot's
  ``time_boot_ms``) onto our clock: ``t_sender + min(arrival - t_sender)`` over a window, so
  delivery jitter does not reach the stamps and a stamp is never later than its arrival.
* :class:`ArrivalStamp` is for cameras that say nothing about exposure (an MJPEG stream, a
  capture without buffer times): a frame is stamped at its arrival minus a configured
  exposure-to-arrival delay, and the stamp's uncertainty is what that delay leaves open
  (configured as well, since no measurement is possible from the stream alone). Both are logged
  when the camera opens.
* :class:`BufferStamp` is for OpenCV captures that give each frame's buffer time
  (``CAP_PROP_POS_MSEC``: V4L2's ``v4l2_buffer.timestamp``, a GStreamer buffer's time, an RTSP
  stream's): the buffer time mapped onto our clock (``synced``: by :class:`CaptureSync`, so the
  grab thread's scheduling jitter leaves the stamps; ``sender``: taken as our clock, which it is
  for V4L2's CLOCK_MONOTONIC under a monotonic companion clock) less the configured delay; a frame
  without a usable buffer time (none, zero, not after the last) is stamped at arrival and counted.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

from pvtpp.fieldchecks import require_non_negative

__all__ = ["CAMERA_STAMP_RECORD", "ArrivalStamp", "BufferStamp", "CaptureSync"]

#: the flight-log record of how a camera without exposure times stamps its frames, written at its
#: first frame: ``{"type": "camera_stamp", "frame_index": ..., "stamp": "arrival", "delay_s": ...,
#: "uncertainty_s": ...}`` (none for the simulator's frames, which carry their capture time)
CAMERA_STAMP_RECORD = "camera_stamp"


class CaptureSync:
    """Maps a sender's capture times onto our clock: ``t_capture + min(arrival - capture)`` over
    the last ``window`` samples (never later than arrival; follows a drifting sender clock)."""

    def __init__(self, window: int = 30) -> None:
        self._d: collections.deque[float] = collections.deque(maxlen=max(1, int(window)))

    def stamp(self, t_arrival_s: float, t_capture_s: float) -> float:
        self._d.append(t_arrival_s - t_capture_s)
        return t_capture_s + min(self._d)

    def reset(self) -> None:
        """Forget the offsets (the sender's clock restarted)."""
        self._d.clear()


@dataclass(frozen=True)
class ArrivalStamp:
    """Exposure time of a frame that carries none: arrival minus ``delay_s`` (exposure to arrival:
    readout, encoding, transfer), known to within ``uncertainty_s`` (one sigma)."""

    delay_s: float = 0.0
    uncertainty_s: float = 0.0

    def __post_init__(self) -> None:
        require_non_negative(self, "delay_s", "uncertainty_s", where="camera stamp")

    def stamp(self, t_arrival_s: float) -> float:
        return t_arrival_s - self.delay_s

    def describe(self) -> str:
        return (
            f"stamped at arrival - {self.delay_s * 1e3:.1f} ms "
            f"(uncertainty {self.uncertainty_s * 1e3:.1f} ms)"
        )


class BufferStamp:
    """A frame's exposure time from its capture buffer's time (see the module docstring):
    ``mode`` ``synced`` or ``sender``, less ``exposure.delay_s``; frames without a usable buffer
    time fall back to ``exposure``'s arrival stamp (:attr:`n_arrival`)."""

    def __init__(self, exposure: ArrivalStamp, mode: str = "synced", window: int = 30) -> None:
        if mode not in ("synced", "sender"):
            raise ValueError(f"buffer stamps are 'synced' or 'sender', got {mode!r}")
        self.exposure = exposure
        self.mode = mode
        self._sync = CaptureSync(window)
        self._last_buffer_s = -math.inf
        self._lags: collections.deque[float] = collections.deque(maxlen=max(1, int(window)))
        self.n_buffer = 0
        self.n_arrival = 0

    def stamp(self, t_arrival_s: float, t_buffer_s: float | None) -> float:
        """The stamp of a frame that arrived at ``t_arrival_s`` with buffer time ``t_buffer_s``."""
        if (
            t_buffer_s is None
            or not math.isfinite(t_buffer_s)
            or t_buffer_s <= 0
            or t_buffer_s == self._last_buffer_s
        ):
            self.n_arrival += 1  # none, or the previous frame's again
            return self.exposure.stamp(t_arrival_s)
        if t_buffer_s < self._last_buffer_s:
            self.reset()  # the capture's clock started again (a reopened device)
        self._last_buffer_s = t_buffer_s
        self.n_buffer += 1
        self._lags.append(t_arrival_s - t_buffer_s)
        t = t_buffer_s if self.mode == "sender" else self._sync.stamp(t_arrival_s, t_buffer_s)
        return t - self.exposure.delay_s

    def reset(self) -> None:
        """Forget the buffer clock (the capture was reopened)."""
        self._sync.reset()
        self._lags.clear()
        self._last_buffer_s = -math.inf

    def arrival_jitter_s(self) -> float | None:
        """How much later than its buffer time a frame arrived, largest less smallest over the
        window: the grab-time jitter the buffer times keep out of the stamps (None: no buffer time)."""
        return max(self._lags) - min(self._lags) if self._lags else None

    def describe(self) -> str:
        return (
            f"stamped at the buffer time ({self.mode}) - {self.exposure.delay_s * 1e3:.1f} ms "
            f"(uncertainty {self.exposure.uncertainty_s * 1e3:.1f} ms); without one at arrival"
        )
