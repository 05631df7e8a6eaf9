"""The tracker contract (pysot / pytracking style): ``init(frame, box)`` then ``track(frame)``.

A tracker never reads a clock and never sees ground truth after ``init``. Trackers that produce
the features PVT++'s visual predictors consume (template of the last neck level, 256x7x7, and the
search feature of the last neck level, 256x31x31, from the tracker's own forward pass) return
them from :meth:`Tracker.features` after each ``init`` / ``track``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from pvtpp.types import Box, TrackerOutput


@dataclass(frozen=True)
class TrackerFeatures:
    """Features of the last ``init``/``track`` call (torch tensors or numpy arrays, batch of 1).

    ``template``: 1 x C x 7 x 7 (set at init, constant afterwards); ``search``: 1 x C x 31 x 31 for
    the frame just tracked (None right after init).
    """

    template: Any
    search: Any | None


def check_bgr_frame(frame: np.ndarray, where: str) -> None:
    """Raise ValueError (naming ``where``) unless ``frame`` is an H x W x 3 uint8 BGR array."""
    if not isinstance(frame, np.ndarray) or frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        desc = (
            f"{frame.dtype} array of shape {frame.shape}"
            if isinstance(frame, np.ndarray)
            else type(frame).__name__
        )
        raise ValueError(f"{where}: expected an H x W x 3 uint8 BGR frame, got {desc}")


class Tracker(ABC):
    """Single-object tracker. Frames are H x W x 3 uint8 arrays in BGR order (OpenCV's)."""

    #: registry id of this tracker kind (set by subclasses)
    name: ClassVar[str] = ""
    #: True when :meth:`features` returns predictor features
    provides_features: ClassVar[bool] = False
    #: True when the same frames and init box always give the same outputs (a fresh instance
    #: per run); trackers whose library seeds its own randomness say False and why in their docs
    deterministic: ClassVar[bool] = True
    #: True when :meth:`set_search_centre` moves the search region of the next :meth:`track`
    #: (Siamese trackers; what the 2021 PVT pre-forecaster uses)
    accepts_search_centre: ClassVar[bool] = False
    #: True when :meth:`set_search_box` sets the next :meth:`track`'s search centre and target size
    #: (an owner that refused boxes puts the tracker back on the last one it trusted)
    accepts_search_box: ClassVar[bool] = False
    #: True when :meth:`redetect` looks for a lost target in a wider region than :meth:`track`'s
    #: (pysot's long-term re-detection; the companion's re-acquisition after LOST)
    can_redetect: ClassVar[bool] = False
    #: True when a runner must call :meth:`set_frame_index` with the index of the frame it passes to
    #: the next ``init`` / ``track`` (the ``gt-noise`` oracle's side channel)
    needs_frame_index: ClassVar[bool] = False
    #: True when the tracker is built with the sequence's ground truth as its first constructor
    #: argument (the ``gt-noise`` oracle: the bench's sequences, a simulated flight's ground-truth
    #: stream; such a tracker registers its class)
    needs_ground_truth: ClassVar[bool] = False
    #: True when the network runs on torch and :meth:`use_device` moves it (``tracking.device``)
    runs_on_torch_device: ClassVar[bool] = False

    @abstractmethod
    def init(self, frame: np.ndarray, box: Box) -> None:
        """Start tracking ``box`` (top-left x, y, w, h in pixels) in ``frame``."""

    @abstractmethod
    def track(self, frame: np.ndarray) -> TrackerOutput:
        """Locate the target in ``frame``; return its box and a confidence score."""

    def set_search_centre(self, cx_px: float, cy_px: float) -> None:
        """Centre the next :meth:`track`'s search region on (cx, cy) instead of the last box's centre
        (the target's size is kept). Only for trackers with ``accepts_search_centre``."""
        raise NotImplementedError(f"tracker {self.name!r} cannot move its search region")

    def set_search_box(self, box: Box) -> None:
        """Search the next :meth:`track` around ``box``, centre and size (the template is kept).
        Only for trackers with ``accepts_search_box``."""
        raise NotImplementedError(f"tracker {self.name!r} cannot be put back on a box")

    def redetect(self, frame: np.ndarray, around: Box, widen: float) -> list[TrackerOutput]:
        """Candidate boxes of the lost target in ``frame``, best first (possibly none), searched
        around ``around`` (centre and size) in a region that grows with ``widen`` from 0 (the normal
        search) to 1 (the tracker's widest); the track itself is not moved and the template is
        kept. Only for trackers with ``can_redetect``."""
        raise NotImplementedError(f"tracker {self.name!r} cannot re-detect a lost target")

    def use_device(self, device: str) -> None:
        """Run the network on torch device ``device`` (``cpu`` or ``cuda``, from
        :func:`pvtpp.devices.resolve_device`), before the first :meth:`init`. Only for trackers
        with ``runs_on_torch_device``."""
        raise NotImplementedError(f"tracker {self.name!r} does not run on a torch device")

    def set_frame_index(self, frame_index: int) -> None:
        """The index of the frame passed to the next ``init`` / ``track``. Only for trackers with
        ``needs_frame_index``."""
        raise NotImplementedError(f"tracker {self.name!r} does not take frame indices")

    def features(self) -> TrackerFeatures | None:
        """Predictor features of the last call, or None for trackers without them."""
        return None
