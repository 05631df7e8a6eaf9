"""One flight's score, whichever command computes it (``mission`` summaries, ``companion cle``):
the follow phase's ground-truth frames (:func:`follow_window`), each paired with the estimate the
flight knew before the next frame's exposure (:func:`pair_frames`, through
:func:`pvtpp.bench.pairing.pair_flight`), scored over the in-view frames (:func:`score_pairs`,
:func:`pvtpp.bench.cle.cle_stats`)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from pvtpp.bench.cle import CleStats, cle_stats
from pvtpp.bench.pairing import pair_flight
from pvtpp.records.flightlog import FlightRecord, Forecast
from pvtpp.records.mission import FrameTruth
from pvtpp.types import Box

__all__ = [
    "FlightScore",
    "FramePairing",
    "follow_phase",
    "follow_window",
    "pair_frames",
    "score_mission",
    "score_pairs",
]


def follow_window(truth: Sequence[FrameTruth], eval_frames: tuple[int, int] | None) -> list[FrameTruth]:
    """The frames ``eval_frames`` (inclusive; summary.json ``frames.eval_first..eval_last``) in
    frame order; none when nothing was evaluated."""
    if eval_frames is None:
        return []
    lo, hi = eval_frames
    return sorted((t for t in truth if lo <= t.frame_index <= hi), key=lambda t: t.frame_index)


def score_pairs(pairs: Sequence[FramePairing]) -> CleStats:
    """CLE / DP@20 / AUC over the in-view frames (a frame without an estimate fails)."""
    in_view = [p for p in pairs if p.truth.in_view]
    return cle_stats([p.cle_px for p in in_view], [p.iou for p in in_view])


@dataclass(frozen=True)
class FramePairing:
    """The estimate paired with one evaluated frame."""

    frame_index: int
    t_s: float
    truth: FrameTruth
    estimate: Box | None
    source: str  # "forecast" | "raw" | "init" | "none"
    cle_px: float  # NaN when the target is out of view, inf when there is no estimate
    iou: float


def pair_frames(
    truth: Sequence[FrameTruth],
    records: Sequence[FlightRecord],
    init_box: Box | None,
    standalone: Sequence[Forecast] = (),
) -> list[FramePairing]:
    """Pair every ground-truth frame with the estimate known before the next frame's exposure
    (:func:`pvtpp.bench.pairing.pair_flight`); ``standalone`` are the log's forecasts made between
    results (``prediction`` lines)."""
    truth = sorted(truth, key=lambda t: t.frame_index)
    chosen = pair_flight([(t.frame_index, t.t_s) for t in truth], records, init_box, standalone)
    out = []
    for gt, est in zip(truth, chosen):
        if not gt.in_view:
            cle, iou = math.nan, math.nan
        elif est.box is None:
            cle, iou = math.inf, 0.0
        else:
            assert gt.box is not None
            cle = est.box.center_distance_px(gt.box)
            iou = est.box.iou(gt.box)
        out.append(FramePairing(gt.frame_index, gt.t_s, gt, est.box, est.source, cle, iou))
    return out


@dataclass(frozen=True)
class FlightScore:
    """A mission's follow-phase score, read back from its files (the numbers of its summary)."""

    eval_first: int | None
    eval_last: int | None
    evaluated: int
    in_view: int
    cle_mean_px: float | None
    cle_median_px: float | None
    dp20: float | None
    auc: float | None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def follow_phase(summary_path: str | Path) -> tuple[tuple[int, int] | None, Box | None]:
    """The follow phase's frames (``frames.eval_first..eval_last``) and the box the tracker was
    started on (``acquisition.box_xywh``) from a mission's summary.json."""
    data = json.loads(Path(summary_path).read_text())
    frames = data.get("frames") or {}
    lo, hi = frames.get("eval_first"), frames.get("eval_last")
    acq = data.get("acquisition") or {}
    box = Box.from_xywh(acq["box_xywh"]) if acq.get("box_xywh") is not None else None
    return ((int(lo), int(hi)) if lo is not None and hi is not None else None), box


def score_mission(
    truth_path: str | Path, log_path: str | Path, summary_path: str | Path | None
) -> FlightScore:
    """Score a mission's flight log against its ``ground_truth.jsonl`` as its summary did: the
    follow phase of ``summary_path`` (without it: every recorded frame, started on no box)."""
    from pvtpp.records.mission import read_flight, read_truth

    truth = read_truth(truth_path)
    records, forecasts = read_flight(log_path)
    if summary_path is not None:
        eval_frames, init_box = follow_phase(summary_path)
    else:
        idx = [t.frame_index for t in truth]
        eval_frames, init_box = ((min(idx), max(idx)) if idx else None), None
    pairs = pair_frames(follow_window(truth, eval_frames), records, init_box, forecasts)
    s = score_pairs(pairs)
    return FlightScore(
        eval_first=None if eval_frames is None else eval_frames[0],
        eval_last=None if eval_frames is None else eval_frames[1],
        evaluated=len(pairs),
        in_view=s.n_frames,
        cle_mean_px=s.mean_px,
        cle_median_px=s.median_px,
        dp20=s.dp20,
        auc=s.auc,
    )
