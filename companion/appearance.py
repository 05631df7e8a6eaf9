"""A colour check for re-acquisition: does a candidate look like the target did when the track began?

The target's colour model is a normalised-chromaticity histogram (``r / (r + g + b)`` and
``g / (r + g + b)``, ``BINS`` x ``BINS`` bins: brightness falls out, so a car in a shadow keeps its
colour) of the central part of the first box (``CORE`` of its width and height: less background).
A candidate's similarity is the Bhattacharyya coefficient of its histogram with the model's (1:
the same colours, 0: none in common). It tells a green car from grey road, a building corner or a
red car; it cannot tell two cars of the same colour apart (the rule's position and size checks,
and nearest-first, are for those).
"""

from __future__ import annotations

import numpy as np

from pvtpp.types import Box

__all__ = ["BINS", "CORE", "colour_histogram", "similarity"]

BINS = 8
CORE = 0.6


def colour_histogram(image: np.ndarray, box: Box) -> np.ndarray | None:
    """The normalised chromaticity histogram of ``box``'s central part of a BGR ``image`` (None:
    the part is outside the image or empty)."""
    h, w = image.shape[:2]
    cw, ch = box.w_px * CORE, box.h_px * CORE
    x0, y0 = max(int(box.cx_px - cw / 2), 0), max(int(box.cy_px - ch / 2), 0)
    x1, y1 = min(int(box.cx_px + cw / 2) + 1, w), min(int(box.cy_px + ch / 2) + 1, h)
    if x1 <= x0 or y1 <= y0:
        return None
    px = image[y0:y1, x0:x1].reshape(-1, 3).astype(np.float64)
    total = px.sum(axis=1) + 1e-9
    r, g = px[:, 2] / total, px[:, 1] / total
    hist, _, _ = np.histogram2d(r, g, bins=BINS, range=((0.0, 1.0), (0.0, 1.0)))
    s = hist.sum()
    return hist / s if s > 0 else None


def similarity(a: np.ndarray, b: np.ndarray) -> float:
    """The Bhattacharyya coefficient of two normalised histograms, in [0, 1]."""
    return float(np.sqrt(a * b).sum())
