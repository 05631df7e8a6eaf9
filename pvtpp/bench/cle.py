"""Centre-location error (CLE) of a trajectory: the one summary (mean, median, DP@20, AUC) used by
``companion cle``, the mission summary and the benchmark's thresholds, plus scoring a flight log
against an annotation file.

DP@20 and AUC use the benchmark's own counting (:func:`pvtpp.bench.metrics.precision_at`,
:func:`~pvtpp.bench.metrics.success_auc`): the fraction of the scored frames with CLE <= 20 px, and
the mean over the 21 IoU thresholds 0, 0.05, ..., 1 of the fraction with IoU strictly above it.
A frame without an estimate has CLE inf (it counts in the denominator and fails).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from pvtpp.bench.metrics import precision_at, success_auc
from pvtpp.data.base import read_annotation
from pvtpp.records.flightlog import FlightRecord, cle_px

__all__ = [
    "DP_THRESHOLD_PX",
    "CleStats",
    "CleSummary",
    "cle_stats",
    "read_annotations",
    "rescore",
    "summarize_cle",
]

DP_THRESHOLD_PX = 20.0


@dataclass(frozen=True)
class CleStats:
    """The CLE summary of ``n_frames`` scored frames (None where there is nothing to average)."""

    n_frames: int
    mean_px: float | None  # over the frames with a finite CLE
    median_px: float | None
    dp20: float | None  # fraction of the n_frames with CLE <= 20 px
    auc: float | None  # when IoUs are given


def _stat(values: np.ndarray, fn) -> float | None:
    return float(fn(values)) if values.size else None


def cle_stats(cle: Sequence[float], iou: Sequence[float] | None = None) -> CleStats:
    """Summary of per-frame CLE (px; inf: no estimate) and, optionally, per-frame IoU."""
    c = np.asarray(cle, dtype=np.float64).reshape(-1)
    n = int(c.size)
    finite = c[np.isfinite(c)]
    return CleStats(
        n_frames=n,
        mean_px=_stat(finite, np.mean),
        median_px=_stat(finite, np.median),
        dp20=precision_at(c) if n else None,
        auc=success_auc(np.asarray(iou, dtype=np.float64)) if (iou is not None and n) else None,
    )


@dataclass(frozen=True)
class CleSummary:
    """``companion cle``: the raw tracker box and the box the controller used, over a flight log."""

    n_records: int
    n_scored: int
    mean_cle_px: float
    median_cle_px: float
    dp20: float  # fraction of scored records with CLE <= 20 px
    mean_cle_pred_px: float
    dp20_pred: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _nan(v: float | None) -> float:
    return math.nan if v is None else v


def summarize_cle(records: Sequence[FlightRecord]) -> CleSummary:
    raw = cle_stats([r.cle_px for r in records if r.cle_px is not None])
    pred = cle_stats([r.cle_pred_px for r in records if r.cle_pred_px is not None])
    return CleSummary(
        n_records=len(records),
        n_scored=raw.n_frames,
        mean_cle_px=_nan(raw.mean_px),
        median_cle_px=_nan(raw.median_px),
        dp20=_nan(raw.dp20),
        mean_cle_pred_px=_nan(pred.mean_px),
        dp20_pred=_nan(pred.dp20),
    )


def read_annotations(path: str | Path) -> list[list[float] | None]:
    """UAV123-style ground truth (:func:`pvtpp.data.base.read_annotation`: one ``x,y,w,h`` line per
    frame), frame ``i`` at index ``i``; a line with NaN (target absent) is None."""
    return [row if all(math.isfinite(v) for v in row) else None for row in read_annotation(path).tolist()]


def _gt_at(gt: Sequence[list[float] | None], frame: float | None) -> list[float] | None:
    if frame is None:
        return None
    i = round(frame)
    return gt[i] if 0 <= i < len(gt) else None


def rescore(records: Iterable[FlightRecord], gt: Sequence[list[float] | None]) -> list[FlightRecord]:
    """Records with gt / CLE fields recomputed against an annotation list."""
    out = []
    for r in records:
        g = _gt_at(gt, r.frame_index)
        gp = _gt_at(gt, r.pred_frame)
        out.append(
            replace(
                r,
                gt_xywh=g,
                gt_pred_xywh=gp,
                cle_px=cle_px(r.box_xywh, g),
                cle_pred_px=cle_px(r.pred_box_xywh, gp),
            )
        )
    return out
