"""Success and precision exactly as the e-LAE toolkit (``pysot/utils/statistics.py``) computes them.

* success: fraction of frames with IoU strictly greater than each of 21 thresholds
  ``np.arange(0, 1.05, 0.05)``; AUC = the mean of those 21 values. A frame whose ground truth has
  any value <= 0 (or NaN) gets IoU -1, i.e. it fails at every threshold;
* precision: fraction of frames whose centre distance is <= each threshold ``np.arange(0, 51, 1)``
  px, with centres ``x + (w - 1) / 2``; DP = precision at 20 px. A frame whose ground-truth centre has
  a coordinate <= 0 (or NaN) gets distance -1, which the toolkit counts as *within* every threshold;
  ``strict=True`` counts it as a miss instead;
* every frame stays in the denominator; frames flagged absent are removed from both trajectories
  while the denominator stays the full frame count.

Curves for all σ at once: ``pred`` is ``(S, N, 4)``. Counting per threshold uses ``searchsorted``
on the threshold array (the same float thresholds the toolkit compares against) and a histogram,
not an (S, N, thresholds) comparison.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pvtpp.bench.pairing import Pairing

__all__ = [
    "DP_INDEX",
    "PRECISION_THRESHOLDS",
    "SUCCESS_THRESHOLDS",
    "batch_curves",
    "centers",
    "iou_xywh",
    "precision_at",
    "precision_curves",
    "success_auc",
    "success_curves",
]

SUCCESS_THRESHOLDS = np.arange(0, 1.05, 0.05)  # 21 values, as the toolkit
PRECISION_THRESHOLDS = np.arange(0, 51, 1)  # 51 values
DP_INDEX = 20  # precision at 20 px


def iou_xywh(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of ``x, y, w, h`` boxes (broadcasting), clipped to [0, 1] like the toolkit's overlap_ratio."""
    left = np.maximum(a[..., 0], b[..., 0])
    right = np.minimum(a[..., 0] + a[..., 2], b[..., 0] + b[..., 2])
    top = np.maximum(a[..., 1], b[..., 1])
    bottom = np.minimum(a[..., 1] + a[..., 3], b[..., 1] + b[..., 3])
    inter = np.maximum(0.0, right - left) * np.maximum(0.0, bottom - top)
    union = a[..., 2] * a[..., 3] + b[..., 2] * b[..., 3] - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = inter / union
    return np.clip(iou, 0.0, 1.0)


def centers(boxes: np.ndarray) -> np.ndarray:
    """The toolkit's pixel centre ``x + (w - 1) / 2``, ``y + (h - 1) / 2``."""
    return np.stack(
        [boxes[..., 0] + (boxes[..., 2] - 1) / 2, boxes[..., 1] + (boxes[..., 3] - 1) / 2], axis=-1
    )


def _visible(gt: np.ndarray, pred: np.ndarray, visible: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    if visible is None:
        return gt, pred
    return gt[visible], pred[:, visible]


def _count_greater(values: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """``out[s, k] = #(values[s] > thresholds[k])`` for a (S, N) array."""
    s, _ = values.shape
    nt = thresholds.size
    idx = np.searchsorted(thresholds, values, side="left")  # number of thresholds < value
    hist = np.bincount((idx + (nt + 1) * np.arange(s)[:, None]).ravel(), minlength=s * (nt + 1)).reshape(
        s, nt + 1
    )
    # value > thr[k]  <=>  idx > k
    return hist[:, ::-1].cumsum(axis=1)[:, ::-1][:, 1:]


def _count_at_most(values: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """``out[s, k] = #(values[s] <= thresholds[k])`` for a (S, N) array (NaN/inf never counted)."""
    s, _ = values.shape
    nt = thresholds.size
    idx = np.searchsorted(thresholds, values, side="left")  # value <= thr[k]  <=>  idx <= k
    idx = np.where(np.isnan(values), nt, idx)
    hist = np.bincount((idx + (nt + 1) * np.arange(s)[:, None]).ravel(), minlength=s * (nt + 1)).reshape(
        s, nt + 1
    )
    return hist.cumsum(axis=1)[:, :nt]


def success_curves(gt: np.ndarray, pred: np.ndarray, visible: np.ndarray | None = None) -> np.ndarray:
    """``(S, 21)`` success rates of ``pred`` ``(S, N, 4)`` against ``gt`` ``(N, 4)``."""
    n_frame = gt.shape[0]
    gt, pred = _visible(gt, pred, visible)
    valid = np.sum(gt > 0, axis=1) == 4
    iou = np.where(valid[None, :], iou_xywh(gt[None], pred), -1.0)
    iou = np.where(np.isnan(iou), -1.0, iou)
    return _count_greater(iou, SUCCESS_THRESHOLDS) / float(n_frame)


def precision_curves(
    gt: np.ndarray, pred: np.ndarray, visible: np.ndarray | None = None, strict: bool = False
) -> np.ndarray:
    """``(S, 51)`` precision rates; ``strict`` counts frames with an invalid GT centre as misses."""
    n_frame = gt.shape[0]
    gt, pred = _visible(gt, pred, visible)
    gc, pc = centers(gt), centers(pred)
    valid = np.sum(gc > 0, axis=1) == 2
    with np.errstate(invalid="ignore"):
        dist = np.sqrt(np.sum((gc[None] - pc) ** 2, axis=-1))
    dist = np.where(valid[None, :], dist, np.inf if strict else -1.0)
    return _count_at_most(dist, PRECISION_THRESHOLDS) / float(n_frame)


def success_auc(iou: np.ndarray, n_frames: int | None = None) -> float:
    """AUC of one trajectory from its per-frame IoU: the mean over :data:`SUCCESS_THRESHOLDS` of the
    fraction of ``n_frames`` (default: all given) with IoU strictly above the threshold (NaN fails)."""
    iou = np.asarray(iou, dtype=np.float64).reshape(1, -1)
    n = iou.shape[1] if n_frames is None else n_frames
    iou = np.where(np.isnan(iou), -1.0, iou)
    return float((_count_greater(iou, SUCCESS_THRESHOLDS)[0] / float(n)).mean())


def precision_at(dist_px: np.ndarray, n_frames: int | None = None) -> float:
    """DP of one trajectory from its per-frame centre distances: the fraction of ``n_frames``
    (default: all given) with a distance of at most 20 px (NaN and inf fail)."""
    dist = np.asarray(dist_px, dtype=np.float64).reshape(1, -1)
    n = dist.shape[1] if n_frames is None else n_frames
    return float(_count_at_most(dist, PRECISION_THRESHOLDS)[0, DP_INDEX] / float(n))


def _frame_bins(gt: np.ndarray, boxes: np.ndarray, strict: bool) -> tuple[np.ndarray, np.ndarray]:
    """Success and precision threshold bins for paired (ground-truth row, box) arrays."""
    valid = np.sum(gt > 0, axis=1) == 4
    iou = np.where(valid, iou_xywh(gt, boxes), -1.0)
    iou[np.isnan(iou)] = -1.0
    sbin = np.searchsorted(SUCCESS_THRESHOLDS, iou, side="left")  # iou > thr[k]  <=>  sbin > k
    gc, pc = centers(gt), centers(boxes)
    validc = np.sum(gc > 0, axis=1) == 2
    dist = np.hypot(gc[:, 0] - pc[:, 0], gc[:, 1] - pc[:, 1])
    dist = np.where(validc, dist, np.inf if strict else -1.0)
    pbin = np.searchsorted(PRECISION_THRESHOLDS, dist, side="left")  # dist <= thr[k]  <=>  pbin <= k
    pbin[np.isnan(dist)] = PRECISION_THRESHOLDS.size
    return sbin, pbin


def batch_curves(
    items: Sequence[tuple[np.ndarray, Pairing, np.ndarray | None]], strict: bool = False
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Success ``(S, 21)`` and precision ``(S, 51)`` curves for many sequences at once.

    Each item is ``(gt (N, 4), pairing, visible (N,) | None)`` with the pairing from
    :func:`pvtpp.bench.pairing.pair_changes`; the result equals :func:`success_curves` /
    :func:`precision_curves` on ``pairing.chosen_boxes()``.

    A frame's chosen box changes with σ only a few times, so the per-frame metric is computed only
    at the change points (for all sequences in one go), and each σ's histogram of threshold bins
    is the previous σ's, updated by those changes.
    """
    if not items:
        return []
    ns, npr = SUCCESS_THRESHOLDS.size + 1, PRECISION_THRESHOLDS.size + 1
    n_sig = items[0][1].n_sigmas
    gts, bxs, rows, firsts, n_frames = [], [], [], [], []
    for q, (gt, pr, visible) in enumerate(items):
        if pr.n_sigmas != n_sig or pr.n_frames != gt.shape[0]:
            raise ValueError("pairing does not match the ground truth or the other items' σ count")
        n_frames.append(gt.shape[0])
        frames, sig_idx, box_idx = pr.frames, pr.sigma_idx, pr.box_idx
        if visible is not None:
            keep = visible[frames]
            frames, sig_idx, box_idx = frames[keep], sig_idx[keep], box_idx[keep]
        gts.append(gt[frames])
        bxs.append(pr.boxes[box_idx])
        rows.append(sig_idx + q * n_sig)
        firsts.append(sig_idx == 0)
    sbin, pbin = _frame_bins(np.concatenate(gts), np.concatenate(bxs), strict)
    row = np.concatenate(rows)
    later = np.flatnonzero(~np.concatenate(firsts))  # a frame's change after σ index 0 ...
    prev = later - 1  # ... replaces its previous entry (same frame, smaller σ)
    r = np.concatenate([row, row[later]])
    w = np.concatenate([np.ones(row.size), -np.ones(later.size)])
    n_rows = len(items) * n_sig
    d_s = np.bincount(r * ns + np.concatenate([sbin, sbin[prev]]), w, n_rows * ns).reshape(
        len(items), n_sig, ns
    )
    d_p = np.bincount(r * npr + np.concatenate([pbin, pbin[prev]]), w, n_rows * npr).reshape(
        len(items), n_sig, npr
    )
    hist_s = np.rint(np.cumsum(d_s, axis=1))
    hist_p = np.rint(np.cumsum(d_p, axis=1))
    succ = hist_s[:, :, ::-1].cumsum(axis=2)[:, :, ::-1][:, :, 1:]
    prec = hist_p.cumsum(axis=2)[:, :, : PRECISION_THRESHOLDS.size]
    return [(succ[q] / float(n), prec[q] / float(n)) for q, n in enumerate(n_frames)]
