"""Capture stamps on the companion's clock, for every source (and for telemetry time stamps).

* :class:`CaptureSync` maps a sender's times (a frame header's capture time, an autopilot's
  ``time_boot_ms``) onto our clock: ``t_sender + min(arrival - t_sender)`` over a window, so
  delivery jitter does not reach the stamps and a stamp is never later than its arrival.
* :class:`ArrivalStamp` is for cameras that say nothing about exposure (V4L2 through OpenCV, an
  MJPEG stream, RTSP): a frame is stamped at its arrival minus a configured exposure-to-arrival
  delay, and the stamp's uncertainty is what that delay leaves open (configured as well, since
  no measurement is possible from the stream alone). Both are logged when the camera opens.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

from pvtpp.fieldchecks import require_non_negative

__all__ = ["CAMERA_STAMP_RECORD", "ArrivalStamp", "CaptureSync"]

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
