"""Mission summaries: metrics from the flight log + ground truth, plots, summary.json.

How each number is computed (also in docs/missions.md):

* The evaluated frames are the camera frames from the acquisition frame (the one whose
  ground-truth box was sent with TRACK_RECTANGLE) to the end of the follow phase, inclusive.
* For each evaluated frame ``i`` the system's estimate is what it knew before the next frame
  ``i + 1`` was exposed (the e-LAE pairing with σ just under one frame): a forecast made for frame
  ``i`` (``target_frame`` rounds to ``i``; from a result record or a standalone ``prediction``
  line) with ``t_made_s < t_(i+1)`` wins (the latest made); otherwise the latest
  raw tracker output with ``t_done_s < t_(i+1)``; before the first output, the box sent with
  TRACK_RECTANGLE. (For the last frame, ``t_(i+1)`` is ``t_i`` plus the median frame interval.)
* CLE is the distance between estimate and ground-truth box centres (px). ``cle_mean_px`` and
  ``cle_median_px`` are over frames with the target in view (IN_VIEW or PARTIAL) and an estimate.
* ``dp20``: fraction of in-view frames with CLE <= 20 px; ``auc``: mean over the 21 IoU thresholds
  0, 0.05, ..., 1 of the fraction of in-view frames with IoU strictly above it. A frame without an
  estimate counts as a failure in both (CLE infinite, IoU 0).
* ``target_in_view_ratio``: fraction of evaluated frames whose ground truth is not OUT_OF_VIEW.
* ``target_in_frame_ratio``: fraction of evaluated frames with the target in the camera's frame:
  in view, or hidden behind something (a tree, a roof) with its centre inside the image
  (``FrameTruth.in_frame``; null for a run recorded without it). The difference to the in-view
  ratio is the occlusion's share, which no tracker or controller can see through.
* ``lost_events``: runs of at least ``lost_min_frames`` consecutive evaluated frames in which the
  target is out of view or the estimate does not overlap it (IoU 0), each counted once.
* ``reacquired_events``: the times the companion re-acquired a lost target by re-detection in the
  evaluated frames (flight-log records with reason ``reacquired``, :mod:`companion.reacquire`).
* ``follow_distance_rmse_m``: RMSE of (horizontal vehicle-target distance - standoff_m) over the
  evaluated frames with a known vehicle position.
* :func:`wrong_object_time`: the in-view frames whose *estimate* does not overlap the target's
  ground-truth box (IoU 0), as a count, in seconds and as a fraction of the in-view frames.
  summary.json's ``wrong_object`` is the tracker's box instead
  (:func:`missions.recovery.tracked_wrong_object`, added by :mod:`missions.summary`).
* ``latency_ms``: median and 90th percentile of tracker + predictor time (``t_done_s - t_start_s``;
  the companion's ``t_done_s`` includes the predictor's cost) of the flight-log records that
  started within the evaluated window.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.reacquire import REACQUIRED_REASON
from missions.records import FrameTruth
from pvtpp.bench.cle import DP_THRESHOLD_PX
from pvtpp.bench.flight_score import FramePairing, follow_window, pair_frames, score_pairs
from pvtpp.bench.plots import CleMarks, CleSeries, pyplot, save, series_styles
from pvtpp.bench.plots import plot_cle as plot_cle_series
from pvtpp.records.flightlog import FlightRecord, Forecast
from pvtpp.types import Box

__all__ = [
    "DP_THRESHOLD_PX",
    "QUALITY_COLUMNS",
    "FramePairing",
    "WrongObject",
    "annotate_video",
    "compute_summary",
    "pair_frames",
    "plot_cle",
    "plot_trajectories",
    "write_json",
    "wrong_object_time",
]

log = logging.getLogger(__name__)

#: a flight's tracking-quality keys of summary.json in the order every table shows them after the
#: mean CLE (mission compare, the recovery table, the manoeuvre grid): a new metric goes here once
QUALITY_COLUMNS = (
    "dp20",
    "auc",
    "target_in_view_ratio",
    "target_in_frame_ratio",
    "lost_events",
    "reacquired_events",
)

_EPS_S = 1e-9


def _lost_events(pairs: Sequence[FramePairing], min_frames: int) -> int:
    events = 0
    run = 0
    for p in pairs:
        lost = (not p.truth.in_view) or not (p.iou > 0.0)
        run = run + 1 if lost else 0
        if run == min_frames:
            events += 1
    return events


def _reacquired_events(records: Sequence[FlightRecord], lo: int | None, hi: int | None) -> int:
    return sum(
        1
        for r in records
        if r.reason == REACQUIRED_REASON and lo is not None and hi is not None and lo <= r.frame_index <= hi
    )


def _in_frame_ratio(pairs: Sequence[FramePairing]) -> float | None:
    known = [p.truth.in_frame for p in pairs if p.truth.in_frame is not None]
    return sum(known) / len(known) if known and len(known) == len(pairs) else None


@dataclass(frozen=True)
class WrongObject:
    """The frames in which the system followed something else: the target is in view and the
    estimate does not overlap its ground-truth box (IoU 0)."""

    frames: int
    time_s: float  # frames x the median frame interval of the evaluated frames
    ratio: float | None  # of the in-view frames (None: none in view)


def wrong_object_time(pairs: Sequence[FramePairing]) -> WrongObject:
    """:class:`WrongObject` of a pairing (frames without an estimate are not counted)."""
    in_view = [p for p in pairs if p.truth.in_view]
    n = sum(1 for p in in_view if p.estimate is not None and not (p.iou > 0.0))
    dts = np.diff([p.t_s for p in pairs])
    dt = float(np.median(dts)) if len(dts) else 0.0
    return WrongObject(n, n * dt, (n / len(in_view)) if in_view else None)


def _stat(values: Sequence[float], fn) -> float | None:
    return float(fn(np.asarray(values, dtype=float))) if len(values) else None


def compute_summary(
    truth: Sequence[FrameTruth],
    records: Sequence[FlightRecord],
    *,
    init_box: Box | None,
    eval_frames: tuple[int, int] | None,
    standoff_m: float,
    lost_min_frames: int = 5,
    meta: Mapping[str, Any] | None = None,
    forecasts: Sequence[Forecast] = (),
) -> tuple[dict[str, Any], list[FramePairing]]:
    """The summary dict (JSON-ready, deterministic) and the per-frame pairing it came from.

    ``eval_frames`` is the inclusive frame range of the follow phase; None means nothing was
    evaluated (e.g. the mission failed before acquisition): the metrics are then null.
    """
    lo, hi = eval_frames if eval_frames is not None else (None, None)
    window = follow_window(truth, eval_frames)
    pairs = pair_frames(window, records, init_box, forecasts)
    in_view = [p for p in pairs if p.truth.in_view]
    n_in_view = len(in_view)
    cle = score_pairs(pairs)
    dists = []
    for p in pairs:
        v = p.truth.vehicle_ned_m
        if v is None or not all(math.isfinite(x) for x in v[:2]):
            continue
        tn, te, _ = p.truth.target_ned_m
        dists.append(math.hypot(tn - v[0], te - v[1]) - standoff_m)
    rmse = math.sqrt(sum(d * d for d in dists) / len(dists)) if dists else None
    if lo is not None:
        t_lo = window[0].t_s if window else -math.inf
        t_hi = window[-1].t_s if window else math.inf
        lat_recs = [r for r in records if t_lo - _EPS_S <= r.t_start_s <= t_hi + _EPS_S]
    else:
        lat_recs = []
    lat_ms = [r.latency_s * 1000.0 for r in lat_recs if math.isfinite(r.latency_s)]
    summary: dict[str, Any] = {
        "cle_mean_px": cle.mean_px,
        "cle_median_px": cle.median_px,
        "dp20": cle.dp20,
        "auc": cle.auc,
        "target_in_view_ratio": (n_in_view / len(pairs)) if pairs else None,
        "target_in_frame_ratio": _in_frame_ratio(pairs),
        "lost_events": _lost_events(pairs, lost_min_frames) if pairs else None,
        "reacquired_events": _reacquired_events(records, lo, hi) if pairs else None,
        "follow_distance_rmse_m": rmse,
        "latency_ms": {
            "median": _stat(lat_ms, np.median),
            "p90": _stat(lat_ms, lambda a: np.percentile(a, 90)),
        },
        "frames": {
            "eval_first": lo,
            "eval_last": hi,
            "evaluated": len(pairs),
            "in_view": n_in_view,
            "without_estimate": sum(1 for p in in_view if p.estimate is None),
            "from_forecast": sum(1 for p in pairs if p.source == "forecast"),
            "processed": len(lat_recs),
        },
    }
    if meta:
        summary = {**dict(meta), **summary}
    return summary, pairs


def _clean(obj: Any) -> Any:
    """JSON has no NaN: non-finite floats become null; numpy scalars become Python numbers."""
    if isinstance(obj, Mapping):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(float(obj)) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_json(path: str | Path, data: Any) -> Path:
    """Atomic, sorted-key JSON (identical inputs give identical bytes)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_clean(data), indent=2, sort_keys=True, allow_nan=False) + "\n")
    tmp.replace(path)
    return path


def plot_cle(pairs: Sequence[FramePairing], path: str | Path, title: str = "") -> Path:
    """CLE over mission time, with the 20 px line and out-of-view / no-estimate frames marked."""
    t = [p.t_s for p in pairs]
    return plot_cle_series(
        [CleSeries("CLE", t, [p.cle_px for p in pairs])],
        path,
        title or "CLE over time",
        marks=[
            CleMarks("out of view", [p.t_s for p in pairs if not p.truth.in_view], "|", "red"),
            CleMarks("no estimate", [p.t_s for p in pairs if math.isinf(p.cle_px)], "x", "black"),
        ],
        xlabel="mission time (s)",
    )


def annotate_video(
    raw_path: str | Path,
    frame_indices: Sequence[int],
    pairs: Sequence[FramePairing],
    out_path: str | Path,
    fps: float = 30.0,
) -> Path:
    """Draw ground truth (green), the paired estimate (red) and the CLE on the recorded frames."""
    import cv2

    by_frame = {p.frame_index: p for p in pairs}
    cap = cv2.VideoCapture(str(raw_path))
    writer = None
    try:
        for idx in frame_indices:
            ok, img = cap.read()
            if not ok:
                break
            if writer is None:
                h, w = img.shape[:2]
                writer = cv2.VideoWriter(str(out_path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
            p = by_frame.get(idx)
            if p is not None:
                for box, color in ((p.truth.box, (0, 200, 0)), (p.estimate, (0, 0, 255))):
                    if box is not None and box.is_finite():
                        x1, y1, x2, y2 = (round(v) for v in box.to_corners())
                        cv2.rectangle(img, (x1, y1), (x2, y2), color, 2)
                text = f"frame {idx}  CLE {p.cle_px:.1f} px  ({p.source})"
            else:
                text = f"frame {idx}"
            cv2.putText(img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
            writer.write(img)
    finally:
        cap.release()
        if writer is not None:
            writer.release()
    return Path(out_path)


def plot_trajectories(
    truth: Sequence[FrameTruth],
    path: str | Path,
    title: str = "",
    frames: tuple[int, int] | None = None,
) -> Path:
    """Top view (east right, north up) of the vehicle and target tracks; with ``frames`` (the
    follow phase, first and last frame index) only those frames, so take-off and landing do not
    stretch the picture. Start points are dots, end points crosses."""
    plt = pyplot()
    if frames is not None:
        truth = [t for t in truth if frames[0] <= t.frame_index <= frames[1]]
    fig, ax = plt.subplots(figsize=(6, 6))
    target, vehicle = series_styles(2)
    tn = [t.target_ned_m[0] for t in truth]
    te = [t.target_ned_m[1] for t in truth]
    ax.plot(te, tn, label="target", **target)
    veh = [t.vehicle_ned_m for t in truth if t.vehicle_ned_m is not None]
    if veh:
        ax.plot([v[1] for v in veh], [v[0] for v in veh], label="vehicle", **vehicle)
        ax.scatter([veh[0][1]], [veh[0][0]], color=vehicle["color"], marker="o", s=20)
        ax.scatter([veh[-1][1]], [veh[-1][0]], color=vehicle["color"], marker="x", s=30)
    if tn:
        ax.scatter([te[0]], [tn[0]], color=target["color"], marker="o", s=20)
        ax.scatter([te[-1]], [tn[-1]], color=target["color"], marker="x", s=30)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    if frames is not None and truth:
        span = f"follow phase, {truth[-1].t_s - truth[0].t_s:.1f} s (frames {frames[0]}-{frames[1]})"
    else:
        span = "whole flight"
    ax.set_title(f"{title or 'top view'}\n{span}", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return save(fig, path)
