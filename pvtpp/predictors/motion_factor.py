"""Normalised box motions and the relative motion factor (the paper's Eq. "general").

A motion between two boxes in centre form ``(cx, cy, w, h)`` is
``m = [Δcx / w_prev, Δcy / h_prev, log(w / w_prev), log(h / h_prev)]``. The predictors' input is the
last k motions with each also divided by its frame gap (a k × 8 array); the network's raw output for
offset n is multiplied by the motion factor ``p = mean_k |m / gap|`` (per component) and applied to
the latest box. numpy only: used by the predictors at run time and by the training sampler.
"""

from __future__ import annotations

import numpy as np

__all__ = ["apply_motion", "box_motion", "motion_input", "motion_scale"]


def box_motion(prev_cxcywh: np.ndarray, cur_cxcywh: np.ndarray) -> np.ndarray:
    """Normalised motion from ``prev`` to ``cur`` (arrays ``...×4`` in centre form)."""
    prev = np.asarray(prev_cxcywh, dtype=np.float64)
    cur = np.asarray(cur_cxcywh, dtype=np.float64)
    if np.any(prev[..., 2:] <= 0) or np.any(cur[..., 2:] <= 0):
        raise ValueError("box_motion: boxes need positive width and height")
    return np.concatenate(
        [
            (cur[..., 0:1] - prev[..., 0:1]) / prev[..., 2:3],
            (cur[..., 1:2] - prev[..., 1:2]) / prev[..., 3:4],
            np.log(cur[..., 2:4] / prev[..., 2:4]),
        ],
        axis=-1,
    )


def apply_motion(cxcywh: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """The box reached from ``cxcywh`` by ``motion`` (broadcasts: box ``...×4``, motion ``...×4``)."""
    b = np.asarray(cxcywh, dtype=np.float64)
    m = np.asarray(motion, dtype=np.float64)
    return np.stack(
        [
            b[..., 0] + m[..., 0] * b[..., 2],
            b[..., 1] + m[..., 1] * b[..., 3],
            b[..., 2] * np.exp(m[..., 2]),
            b[..., 3] * np.exp(m[..., 3]),
        ],
        axis=-1,
    )


def motion_input(motions: np.ndarray, gaps_frames: np.ndarray) -> np.ndarray:
    """``[m, m / gap]`` per step: ``k×4`` motions and ``k`` gaps -> ``k×8``."""
    m = np.asarray(motions, dtype=np.float64)
    g = np.asarray(gaps_frames, dtype=np.float64).reshape(*m.shape[:-1], 1)
    if np.any(g <= 0):
        raise ValueError(f"motion_input: frame gaps must be positive, got {g.ravel().tolist()}")
    return np.concatenate([m, m / g], axis=-1)


def motion_scale(motions: np.ndarray, gaps_frames: np.ndarray) -> np.ndarray:
    """The relative motion factor ``mean_k |m / gap|`` (``...×k×4`` -> ``...×4``)."""
    x = motion_input(motions, gaps_frames)
    return np.abs(x[..., 4:]).mean(axis=-2)
