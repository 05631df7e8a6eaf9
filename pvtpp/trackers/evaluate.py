"""Offline one-pass evaluation (OPE) of trackers on held-out synthetic aerial sequences.

Success AUC: mean over IoU thresholds ``0, 0.05, ..., 1`` of the fraction of frames with
``IoU > threshold`` (pysot / e-LAE ``success_overlap``). DP: fraction of frames whose centre error
is at most 20 px (centres ``x + (w - 1) / 2``, as the e-LAE toolkit). Frame 0 (the init frame)
is excluded from both. FPS is measured per ``track`` call with an injected clock.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from pvtpp.clock import Clock, MonotonicClock
from pvtpp.data.aerial import AerialConfig, AerialSequence, generate_sequence
from pvtpp.types import Box

__all__ = ["EvalResult", "evaluate_trackers", "precision_curve", "run_sequence", "success_curve"]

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

    def to_json(self) -> dict:
        return asdict(self)


def run_sequence(tracker: object, seq: AerialSequence, clock: Clock) -> tuple[list[Box], list[float]]:
    """Init on frame 0 with the ground truth, track the rest; boxes and per-frame seconds."""
    tracker.init(seq.frames[0], seq.boxes[0])  # type: ignore[attr-defined]
    boxes = [seq.boxes[0]]
    times = []
    for frame in seq.frames[1:]:
        t0 = clock.now_s()
        out = tracker.track(frame)  # type: ignore[attr-defined]
        times.append(clock.now_s() - t0)
        boxes.append(out.box)
    return boxes, times


def evaluate_trackers(
    tracker_ids: Sequence[str],
    seeds: Sequence[int],
    config: AerialConfig | None = None,
    checkpoint: str | Path | None = None,
    clock: Clock | None = None,
    progress: bool = True,
) -> list[EvalResult]:
    from tqdm import tqdm

    from pvtpp.trackers import load_tracker

    clock = clock or MonotonicClock()
    seqs = [generate_sequence(s, config) for s in tqdm(seeds, desc="sequences", disable=not progress)]
    results = []
    for tid in tracker_ids:
        pred_all, gt_all, times, per_seq = [], [], [], {}
        for seq in tqdm(seqs, desc=tid, disable=not progress):
            tracker = load_tracker(tid, checkpoint=checkpoint)
            boxes, t = run_sequence(tracker, seq, clock)
            pred_all += boxes[1:]
            gt_all += seq.boxes[1:]
            times += t
            per_seq[seq.name] = float(success_curve(boxes[1:], seq.boxes[1:]).mean())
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
        )
        log.info("%s: AUC %.3f DP %.3f FPS %.1f", tid, res.auc, res.dp, res.fps)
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
