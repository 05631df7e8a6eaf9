"""A colour check: does a box look like the target did when the track began?

The target's colour model is a normalised-chromaticity histogram (``r / (r + g + b)`` and
``g / (r + g + b)``, ``BINS`` x ``BINS`` bins: brightness falls out, so a car in a shadow keeps its
colour) of the central part of the first box (``CORE`` of its width and height: less background).
A candidate's similarity is the Bhattacharyya coefficient of its histogram with the model's (1:
the same colours, 0: none in common). It tells a green car from grey road, a building corner or a
red car; it cannot tell two cars of the same colour apart (the rule's position and size checks,
and nearest-first, are for those).

Two users: the re-acquisition's candidates (:mod:`companion.reacquire`, ``min_appearance``) and,
while tracking, :class:`AppearanceWatch` (``tracking.appearance_watch``): the tracker's box that
has left the target for something of other colours while keeping a high score (the tiny SiamRPN
holds a tree's canopy at 0.9+ once the car has gone under it, and the camera then follows the
tree) is no observation, so the loop coasts and, the target lost, searches for it. Each valid box's
similarity with the model is kept for the last ``window`` boxes; while their median is below
``min_similarity`` the box is refused (reason ``appearance``). The median, not one box: a car
turning, in a shadow or partly hidden dips for a box or two (the trees flight at ~45 ms: the car
0.66-0.91 box by box over its first 4 s, the canopy 0.27-0.57).
"""

from __future__ import annotations

import collections
import logging
import math
import statistics
from dataclasses import dataclass

import numpy as np

from pvtpp.fieldchecks import require_in_range, require_integer
from pvtpp.types import Box

log = logging.getLogger(__name__)

__all__ = [
    "APPEARANCE_REASON",
    "BINS",
    "CORE",
    "AppearanceWatch",
    "AppearanceWatchConfig",
    "colour_histogram",
    "similarity",
]

BINS = 8
CORE = 0.6
#: the ``reason`` of an observation the watch refused
APPEARANCE_REASON = "appearance"


def colour_histogram(image: np.ndarray, box: Box, max_pixels: int | None = None) -> np.ndarray | None:
    """The normalised chromaticity histogram of ``box``'s central part of a BGR ``image`` (None:
    the part is outside the image or empty); with ``max_pixels``, of an evenly strided sample of
    at most about that many of its pixels (a box grown over the frame costs what a car's does)."""
    h, w = image.shape[:2]
    cw, ch = box.w_px * CORE, box.h_px * CORE
    x0, y0 = max(int(box.cx_px - cw / 2), 0), max(int(box.cy_px - ch / 2), 0)
    x1, y1 = min(int(box.cx_px + cw / 2) + 1, w), min(int(box.cy_px + ch / 2) + 1, h)
    if x1 <= x0 or y1 <= y0:
        return None
    step = 1
    if max_pixels is not None and (x1 - x0) * (y1 - y0) > max_pixels:
        step = math.ceil(math.sqrt((x1 - x0) * (y1 - y0) / max_pixels))
    px = image[y0:y1:step, x0:x1:step].reshape(-1, 3).astype(np.float64)
    total = px.sum(axis=1) + 1e-9
    r, g = px[:, 2] / total, px[:, 1] / total
    # the bins of np.histogram2d(r, g, BINS, range=((0, 1), (0, 1))), counted in one pass (a bin
    # edge k / BINS is exact in binary, so floor(x * BINS) puts an edge value where histogram2d does)
    ri = np.minimum((r * BINS).astype(np.intp), BINS - 1)
    gi = np.minimum((g * BINS).astype(np.intp), BINS - 1)
    hist = np.bincount(ri * BINS + gi, minlength=BINS * BINS).reshape(BINS, BINS).astype(np.float64)
    s = hist.sum()
    return hist / s if s > 0 else None


def similarity(a: np.ndarray, b: np.ndarray) -> float:
    """The Bhattacharyya coefficient of two normalised histograms, in [0, 1]."""
    return float(np.sqrt(a * b).sum())


@dataclass
class AppearanceWatchConfig:
    """``tracking.appearance_watch`` (see the module docstring)."""

    # off by default: on the trees it ends following the canopy but the target is then searched
    # for and not found, which costs more CLE than it saves (docs/missions.md, "The appearance watch")
    enabled: bool = False
    min_similarity: float = 0.5  # refuse while the median of the last boxes' similarity is below
    window: int = 8  # that many valid boxes (~0.5 s of results at ~45 ms)
    max_pixels: int = 1024  # each box's histogram from at most about this many pixels

    def __post_init__(self) -> None:
        where = "tracking.appearance_watch"
        require_in_range(self, "min_similarity", 0.0, 1.0, where=where)
        require_integer(self, "window", minimum=1, where=where)
        require_integer(self, "max_pixels", minimum=16, where=where)


class AppearanceWatch:
    """The colour check of the tracked boxes (module docstring): :meth:`start` on a track's first
    box, :meth:`check` each valid box after."""

    def __init__(self, config: AppearanceWatchConfig) -> None:
        self.config = config
        self._model: np.ndarray | None = None
        self._recent: collections.deque[float] = collections.deque(maxlen=config.window)
        self.refusing = False
        self.refusals = 0

    def start(self, image: np.ndarray, box: Box) -> None:
        """A track starts on ``box`` in ``image``: the colour model, no history."""
        self._model = colour_histogram(image, box, self.config.max_pixels)
        self.resume()

    def resume(self) -> None:
        """The track resumes on a re-acquired box (the same target: the model is kept)."""
        self._recent.clear()
        self.refusing = False

    def check(self, image: np.ndarray, box: Box) -> str:
        """ "" when ``box`` may stand; else why not (the median similarity of the last boxes)."""
        if self._model is None:
            return ""
        h = colour_histogram(image, box, self.config.max_pixels)
        if h is None:  # nothing of the box in the image: no colour to judge (the pipeline refuses it)
            return ""
        self._recent.append(similarity(self._model, h))
        c = self.config
        median = statistics.median(self._recent) if len(self._recent) == c.window else 1.0
        refusing = median < c.min_similarity
        if refusing != self.refusing:
            self.refusing = refusing
            log.info(
                "appearance watch: boxes %s (median similarity %.2f of the last %d, min %.2f)",
                "refused" if refusing else "accepted again",
                median,
                c.window,
                c.min_similarity,
            )
        if not refusing:
            return ""
        self.refusals += 1
        return f"appearance {median:.2f} < {c.min_similarity:.2f}"
