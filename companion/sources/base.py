"""The frame-source contract: every camera (zenoh stream, OpenCV capture, flight-log replay) is a
:class:`FrameSource` that hands out timestamped :class:`Frame` objects.

A source never crashes the loop on a bad frame: empty images, images of the wrong shape or dtype
and payloads that do not decode are skipped and counted in :class:`SourceStats` (by reason), and
the first few of each kind are logged with the frame index.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.sources.stamps import ArrivalStamp
from companion.wire import CameraIntrinsics, FrameHeader

log = logging.getLogger(__name__)

__all__ = ["Frame", "FrameSource", "RawFrame", "SourceError", "SourceStats", "check_image"]


class SourceError(RuntimeError):
    """A source that cannot be opened or configured (bad URL, missing file, device not there)."""


@dataclass(frozen=True)
class Frame:
    """One camera frame: its index, capture time on the companion's clock and the BGR pixels.

    ``header`` carries the sender's metadata (intrinsics, gimbal and vehicle attitude at exposure)
    when the source has it (zenoh frames do; a video file does not).
    """

    frame_index: int
    t_capture_s: float
    image: np.ndarray
    header: FrameHeader | None = None

    @property
    def width_px(self) -> int:
        return int(self.image.shape[1])

    @property
    def height_px(self) -> int:
        return int(self.image.shape[0])

    @property
    def intrinsics(self) -> CameraIntrinsics | None:
        return self.header.intrinsics if self.header is not None else None


@dataclass(frozen=True)
class RawFrame:
    """What a backend produced before validation (the image may be anything)."""

    frame_index: int
    t_capture_s: float
    image: Any
    header: FrameHeader | None = None


@dataclass
class SourceStats:
    """Counters of one source; ``skipped`` maps a reason (``empty``, ``wrong_shape``...) to a count."""

    received: int = 0
    delivered: int = 0
    skipped: dict[str, int] = field(default_factory=dict)

    @property
    def skipped_total(self) -> int:
        return sum(self.skipped.values())

    def skip(self, reason: str) -> int:
        self.skipped[reason] = self.skipped.get(reason, 0) + 1
        return self.skipped[reason]


def check_image(image: Any, expected_hw: tuple[int, int] | None) -> str | None:
    """None if ``image`` is a usable H x W x 3 uint8 frame (of ``expected_hw`` if given), else a reason."""
    if image is None:
        return "empty"
    if not isinstance(image, np.ndarray):
        return "not_an_array"
    if image.size == 0:
        return "empty"
    if image.dtype != np.uint8:
        return "wrong_dtype"
    if image.ndim != 3 or image.shape[2] != 3:
        return "wrong_shape"
    if expected_hw is not None and tuple(image.shape[:2]) != tuple(expected_hw):
        return "wrong_shape"
    return None


class FrameSource(ABC):
    """A camera. :meth:`poll` returns the frames that arrived since the last call, oldest first.

    ``expected_hw`` (height, width) pins the frame size; when None, the first good frame sets it
    and later frames of another size are skipped as ``wrong_shape``.
    """

    #: True for live sources (devices, streams) whose frames arrive on their own
    live: bool = True
    #: True for sources that can be opened again after a :attr:`failure` (:meth:`reopen`)
    reopenable: bool = False

    def __init__(self, expected_hw: tuple[int, int] | None = None) -> None:
        self.stats = SourceStats()
        self.expected_hw = tuple(expected_hw) if expected_hw is not None else None
        self._last_index: int | None = None

    @abstractmethod
    def _poll_raw(self) -> list[RawFrame]:
        """Backend hook: the raw frames that arrived since the last call."""

    def poll(self) -> list[Frame]:
        out: list[Frame] = []
        for raw in self._poll_raw():
            self.stats.received += 1
            reason = check_image(raw.image, self.expected_hw)
            if reason is None and self._last_index is not None and raw.frame_index <= self._last_index:
                reason = "out_of_order"
            if reason is not None:
                n = self.stats.skip(reason)
                if n <= 3:
                    shape = getattr(raw.image, "shape", None)
                    log.warning("frame %d skipped: %s (image %s)", raw.frame_index, reason, shape)
                continue
            if self.expected_hw is None:
                self.expected_hw = (int(raw.image.shape[0]), int(raw.image.shape[1]))
            self._last_index = raw.frame_index
            self.stats.delivered += 1
            out.append(Frame(raw.frame_index, float(raw.t_capture_s), raw.image, raw.header))
        return out

    def count_undecodable(self, frame_hint: str, exc: Exception) -> None:
        """For backends: record a payload that did not decode."""
        self.stats.received += 1
        n = self.stats.skip("undecodable")
        if n <= 3:
            log.warning("frame %s skipped: payload does not decode: %s", frame_hint, exc)

    @property
    def n_arrived(self) -> int:
        """Payloads that arrived so far, including ones that will not decode (lockstep counts them
        against the frames the simulator announced). A source that reads its frames on demand (a
        file, a device) has none arriving on their own: 0."""
        return 0

    def wait_arrived(self, n: int, timeout_s: float) -> bool:
        """Block (wall time) until ``n`` payloads have arrived in total; False on timeout. A source
        that reads its frames on demand has nothing to wait for: True."""
        return True

    @property
    def arrival_stamp(self) -> ArrivalStamp | None:
        """How a camera without exposure times stamps its frames (arrival less a delay, and the
        stamp's uncertainty); None when the frames carry their own times or follow a file's schedule."""
        return None

    @property
    def stamp_kind(self) -> str:
        """How a camera with an :attr:`arrival_stamp` stamps its frames now: ``arrival``, or
        ``buffer-synced`` / ``buffer-sender`` (a capture's buffer times, ``sources.capture``)."""
        return "arrival"

    def exhausted(self) -> bool:
        """True when a finite source (a file, a replay) has no more frames."""
        return False

    @property
    def failure(self) -> str | None:
        """Why a live source stopped delivering (a read failed), None while it works. The owner
        reopens it (:meth:`reopen`) on a back-off schedule (:class:`~companion.sources.recovery.SourceRecovery`)."""
        return None

    def reopen(self) -> None:
        """Open the device again after a :attr:`failure`; :class:`SourceError` when it cannot be
        reopened now. Only for :attr:`reopenable` sources."""
        raise SourceError(f"{type(self).__name__} cannot be reopened")

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the device / session."""

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
