"""Offline one-pass evaluation (OPE) of trackers on held-out synthetic aerial sequences or on a
dataset on disk (any layout of :mod:`pvtpp.data.formats` with images: UAV123, UAV20L, DTB70 (the
simulator's ``flight-sim dataset`` export), UAVDT).

Success AUC: mean over IoU thresholds ``0, 0.05, ..., 1`` of the fraction of frames with
``IoU > threshold`` (pysot / e-LAE ``success_overlap``). DP: fraction of frames whose centre error
is at most 20 px (centres ``x + (w - 1) / 2``, as the e-LAE toolkit). The tracker is initialised on
the first frame with a valid ground truth; that frame, and frames whose ground truth is missing
(NaN: out of view, fully occluded) or empty, are excluded from both. FPS is measured per ``track``
call with an injected clock. The mean score is the tracker's own confidence over the scored frames
(a network that localises a person but scores it 0.05 cannot start a track in the companion, whose
``tracking.min_score`` is 0.15).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from pvtpp.clock import Clock, MonotonicClock
from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.data.base import Dataset, DatasetError
from pvtpp.data.base import Sequence as DatasetSequence
from pvtpp.types import Box

__all__ = [
    "EvalResult",
    "EvalSequence",
    "check_tracker_ids",
    "dataset_sequences",
    "evaluate_trackers",
    "precision_curve",
    "require_images",
    "run_sequence",
    "success_curve",
]

log = logging.getLogger(__name__)

IOU_THRESHOLDS = np.arange(0, 1.05, 0.05)
DIST_THRESHOLDS = np.arange(0, 51, 1)


def _centres(boxes: Sequence[Box]) -> np.ndarray:
    return np.array([[b.x_px + (b.w_px - 1) / 2, b.y_px + (b.h_px - 1) / 2] for b in boxes])


def success_curve(pred: Sequence[Box], gt: Sequence[Box]) -> np.ndarray:
    iou = np.array([p.iou(g) for p, g in zip(pred, gt)])
    return np.array([(iou > t).mean() for t in IOU_THRESHOLDS])


def precision_curve(pred: Sequence[Box], gt: Sequence[Box]) -> np.ndarray:
    d = np.linalg.norm(_centres(pred) - _centres(gt), axis=1)
    return np.array([(d <= t).mean() for t in DIST_THRESHOLDS])


class EvalSequence(Protocol):
    """What OPE reads of a sequence (an :class:`~pvtpp.data.aerial.AerialSequence` is one)."""

    name: str

    @property
    def frames(self) -> Sequence[np.ndarray]: ...

    @property
    def boxes(self) -> Sequence[Box]: ...


class _DatasetFrames:
    """The images of a dataset sequence, read when indexed."""

    def __init__(self, seq: DatasetSequence) -> None:
        self._seq = seq

    def __len__(self) -> int:
        return self._seq.n_frames

    def __getitem__(self, index: int) -> np.ndarray:
        return self._seq.frame(index)


@dataclass(frozen=True)
class _DatasetEvalSequence:
    name: str
    frames: _DatasetFrames
    boxes: list[Box]


def _valid(box: Box) -> bool:
    v = (box.x_px, box.y_px, box.w_px, box.h_px)
    return all(math.isfinite(x) for x in v) and box.w_px > 0 and box.h_px > 0


def require_images(dataset: Dataset, where: str | Path, who: str) -> None:
    """Raise :class:`DatasetError` naming the remedy when a sequence of ``dataset`` has no images
    (the plain ``<video>.txt`` folder layout is annotations only)."""
    bare = [s.name for s in dataset if not s.has_frames]
    if bare:
        raise DatasetError(
            f"{where}: {len(bare)} sequence(s) without images ({', '.join(bare[:3])}"
            f"{', ...' if len(bare) > 3 else ''}; the plain <video>.txt folder layout holds annotations only): "
            f"{who} needs images; only the oracle tracker gt-noise (pvtpp bench run) runs on annotations, "
            "image trackers need a layout with images (uav123, uav20l, dtb70, uavdt)"
        )


def dataset_sequences(root: str | Path, dataset_format: str | None = None) -> list[_DatasetEvalSequence]:
    """The sequences of the dataset at ``root`` (layout detected unless ``dataset_format``), for OPE."""
    from pvtpp.data.formats import open_dataset

    ds = open_dataset(root, dataset_format)
    require_images(ds, root, "pvtpp tracker eval")
    return [
        _DatasetEvalSequence(s.name, _DatasetFrames(s), [Box.from_xywh(row) for row in s.gt_xywh]) for s in ds
    ]


def check_tracker_ids(tracker_ids: Sequence[str]) -> None:
    """Raise :class:`~pvtpp.registry.UnknownEntryError` for the first id that is not registered."""
    from pvtpp.registries import TRACKERS

    for tid in tracker_ids:
        TRACKERS.resolve(tid)


@dataclass(frozen=True)
class EvalResult:
    tracker: str
    auc: float
    dp: float
    mean_iou: float
    fps: float
    n_frames: int
    success: list[float]
    precision: list[float]
    per_sequence_auc: dict[str, float]
    mean_score: float = math.nan
    per_sequence_score: dict[str, float] | None = None

    def to_json(self) -> dict:
        return asdict(self)


def first_valid_frame(seq: EvalSequence) -> int:
    """The first frame with a valid ground-truth box (where OPE initialises the tracker)."""
    for i, b in enumerate(seq.boxes):
        if _valid(b):
            return i
    raise DatasetError(f"sequence {seq.name!r}: no frame with a valid ground-truth box")


def run_sequence(
    tracker: object, seq: EvalSequence, clock: Clock, start: int = 0, scores: list[float] | None = None
) -> tuple[list[Box], list[float]]:
    """Init on frame ``start`` with the ground truth, track the rest; boxes (from ``start``) and
    per-frame seconds (each frame's score appended to ``scores`` when given)."""
    tracker.init(seq.frames[start], seq.boxes[start])  # type: ignore[attr-defined]
    boxes = [seq.boxes[start]]
    times = []
    for i in range(start + 1, len(seq.frames)):
        frame = seq.frames[i]
        t0 = clock.now_s()
        out = tracker.track(frame)  # type: ignore[attr-defined]
        times.append(clock.now_s() - t0)
        boxes.append(out.box)
        if scores is not None:
            scores.append(float(out.score))
    return boxes, times


def _scored(pred: Sequence[Box], gt: Sequence[Box]) -> tuple[list[Box], list[Box]]:
    """The (prediction, ground truth) pairs of the frames with a valid ground truth."""
    keep = [(p, g) for p, g in zip(pred, gt) if _valid(g)]
    return [p for p, _ in keep], [g for _, g in keep]


def evaluate_trackers(
    tracker_ids: Sequence[str],
    seeds: Sequence[int] = (),
    config: AerialConfig | None = None,
    checkpoint: str | Path | None = None,
    clock: Clock | None = None,
    progress: bool = True,
    sequences: Sequence[EvalSequence] | None = None,
) -> list[EvalResult]:
    """OPE of every tracker on ``sequences`` (e.g. :func:`dataset_sequences`), or on synthetic aerial
    sequences generated from ``seeds`` and ``config``. The ids are checked before any sequence is
    generated or read."""
    from tqdm import tqdm

    from pvtpp.trackers import load_tracker

    check_tracker_ids(tracker_ids)
    clock = clock or MonotonicClock()
    if sequences is None:
        sequences = [
            generate_sequence(s, config) for s in tqdm(seeds, desc="sequences", disable=not progress)
        ]
    results = []
    for tid in tracker_ids:
        pred_all, gt_all, times, per_seq, score_all, per_seq_score = [], [], [], {}, [], {}
        for seq in tqdm(sequences, desc=tid, disable=not progress):
            start = first_valid_frame(seq)
            tracker = load_tracker(tid, checkpoint=checkpoint)
            scores: list[float] = []
            boxes, t = run_sequence(tracker, seq, clock, start, scores)
            pred, gt = _scored(boxes[1:], list(seq.boxes[start + 1 :]))
            kept = [sc for sc, g in zip(scores, seq.boxes[start + 1 :]) if _valid(g)]
            pred_all += pred
            gt_all += gt
            times += t
            score_all += kept
            per_seq[seq.name] = float(success_curve(pred, gt).mean())
            per_seq_score[seq.name] = float(np.mean(kept)) if kept else math.nan
        succ = success_curve(pred_all, gt_all)
        prec = precision_curve(pred_all, gt_all)
        iou = np.array([p.iou(g) for p, g in zip(pred_all, gt_all)])
        res = EvalResult(
            tracker=tid,
            auc=float(succ.mean()),
            dp=float(prec[20]),
            mean_iou=float(iou.mean()),
            fps=float(1.0 / np.median(times)) if times else float("nan"),
            n_frames=len(gt_all),
            success=[float(v) for v in succ],
            precision=[float(v) for v in prec],
            per_sequence_auc=per_seq,
            mean_score=float(np.mean(score_all)) if score_all else math.nan,
            per_sequence_score=per_seq_score,
        )
        log.info("%s: AUC %.3f DP %.3f score %.3f FPS %.1f", tid, res.auc, res.dp, res.mean_score, res.fps)
        results.append(res)
    return results


def plot_curves(results: Sequence[EvalResult], path: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for r in results:
        a1.plot(IOU_THRESHOLDS, r.success, label=f"{r.tracker} [{r.auc:.3f}]")
        a2.plot(DIST_THRESHOLDS, r.precision, label=f"{r.tracker} [{r.dp:.3f}]")
    a1.set(xlabel="IoU threshold", ylabel="success rate", title="Success (AUC)")
    a2.set(xlabel="centre error threshold (px)", ylabel="precision", title="Precision (DP@20)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(p, dpi=100)
    plt.close(fig)
    return p
