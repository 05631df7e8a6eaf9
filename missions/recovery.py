"""The latency recovery of a comparison: how much of what latency costs each predictor wins back.

For a run with predictor ``p`` at latency ``L``, ``recovery = (CLE_none - CLE_p) / (CLE_none -
CLE_zero)`` with ``CLE_none`` the mean CLE of ``none`` at ``L`` and ``CLE_zero`` that of the
zero-latency reference (``none`` at ``fixed_ms: 0``): 0 for ``none`` itself, 1 when the predictor
flies as well as without latency. It is undefined (null) when latency did not cost anything
(``CLE_none <= CLE_zero``) or a run has no mean CLE. ``DIR/recovery.md`` / ``.csv`` show it beside
mean CLE, DP@20, AUC, time in view, lost events and the wrong-object time.

The wrong-object time (:func:`tracked_wrong_object`, summary.json's ``wrong_object``) counts the
evaluated frames, with the target in view, during which the tracker's latest valid box (the
newest result for a frame at or before that one) did not overlap the target's ground-truth box of
its own frame (IoU 0): the tracker was on something else. Frames before the first result, and
results whose own frame had the target out of view, do not count. In seconds it is frames times
the median frame interval; ``ratio`` is of the in-view frames. A run whose summary predates the
key has it recomputed from its files (:func:`run_wrong_object`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from missions.records import FrameTruth
from missions.report import QUALITY_COLUMNS, WrongObject
from missions.spec import MissionSpec
from pvtpp.records.flightlog import FlightRecord

__all__ = [
    "RECOVERY_COLUMNS",
    "read_recovery",
    "recovery",
    "recovery_rows",
    "run_wrong_object",
    "tracked_wrong_object",
    "write_recovery",
    "wrong_object_entry",
]

RECOVERY_COLUMNS = (
    "run",
    "predictor",
    "latency",
    "cle_mean_px",
    "recovery",
    *QUALITY_COLUMNS,
    "wrong_object_s",
    "wrong_object_frames",
    "failure",
)


def recovery(cle_none: float | None, cle_p: float | None, cle_zero: float | None) -> float | None:
    """``(cle_none - cle_p) / (cle_none - cle_zero)``; None where undefined."""
    if cle_none is None or cle_p is None or cle_zero is None:
        return None
    cost = cle_none - cle_zero
    if not (math.isfinite(cost) and cost > 0.0 and math.isfinite(cle_p)):
        return None
    return (cle_none - cle_p) / cost


def tracked_wrong_object(window: Sequence[FrameTruth], records: Sequence[FlightRecord]) -> WrongObject:
    """The wrong-object time of the evaluated frames ``window`` (module docstring)."""
    truth = {t.frame_index: t for t in window}
    frames = sorted(truth)
    results = sorted((r for r in records if r.valid and r.box is not None), key=lambda r: r.frame_index)
    n = in_view = 0
    k = -1
    for f in frames:
        while k + 1 < len(results) and results[k + 1].frame_index <= f:
            k += 1
        if not truth[f].in_view:
            continue
        in_view += 1
        if k < 0:
            continue
        r = results[k]
        own = truth.get(r.frame_index)
        if own is None or not own.in_view or own.box is None or r.box is None:
            continue
        if not (r.box.iou(own.box) > 0.0):
            n += 1
    dts = np.diff([truth[f].t_s for f in frames])
    dt = float(np.median(dts)) if len(dts) else 0.0
    return WrongObject(n, n * dt, (n / in_view) if in_view else None)


def wrong_object_entry(w: WrongObject) -> dict[str, Any]:
    """summary.json's ``wrong_object``."""
    return {"frames": w.frames, "time_s": w.time_s, "ratio": w.ratio}


def run_wrong_object(out_dir: Path, summary: Mapping[str, Any]) -> WrongObject | None:
    """The wrong-object time of a flown run: its summary's ``wrong_object``, else recomputed from
    its ground truth and flight log over the frames its summary evaluated; None without them."""
    from missions.launch import FLIGHT_LOG, GROUND_TRUTH
    from missions.records import read_flight, read_truth

    got = summary.get("wrong_object")
    if isinstance(got, Mapping) and got.get("frames") is not None:
        return WrongObject(int(got["frames"]), float(got["time_s"]), got.get("ratio"))
    frames = summary.get("frames") or {}
    lo, hi = frames.get("eval_first"), frames.get("eval_last")
    truth_path, log_path = out_dir / GROUND_TRUTH, out_dir / FLIGHT_LOG
    if lo is None or hi is None or not truth_path.exists() or not log_path.exists():
        return None
    window = [t for t in read_truth(truth_path) if lo <= t.frame_index <= hi]
    records, _ = read_flight(log_path)
    return tracked_wrong_object(window, records)


def _failure(s: Mapping[str, Any]) -> str:
    f = s.get("failure")
    return "" if not f else str(f.get("kind", "failed"))


def recovery_rows(
    runs: Sequence[tuple[MissionSpec, Path, Mapping[str, Any]]], zero_label: str
) -> list[dict[str, Any]]:
    """One row per run (the zero-latency reference, labelled ``zero_label``, included)."""
    from missions.compare import run_label

    by_label = {run_label(spec): s for spec, _, s in runs}
    cle_zero = (by_label.get(zero_label) or {}).get("cle_mean_px")
    rows = []
    for spec, out_dir, s in runs:
        label = run_label(spec)
        none = by_label.get(f"none@{spec.latency_spec.label}") or {}
        wrong = run_wrong_object(out_dir, s)
        rows.append(
            {
                "run": label,
                "predictor": spec.predictor.name,
                "latency": spec.latency_spec.label,
                "cle_mean_px": s.get("cle_mean_px"),
                "recovery": None
                if label == zero_label
                else recovery(none.get("cle_mean_px"), s.get("cle_mean_px"), cle_zero),
                "dp20": s.get("dp20"),
                "auc": s.get("auc"),
                "target_in_view_ratio": s.get("target_in_view_ratio"),
                "target_in_frame_ratio": s.get("target_in_frame_ratio"),
                "lost_events": s.get("lost_events"),
                "reacquired_events": s.get("reacquired_events"),
                "wrong_object_s": None if wrong is None else wrong.time_s,
                "wrong_object_frames": None if wrong is None else wrong.frames,
                "failure": _failure(s),
            }
        )
    return rows


def write_recovery(rows: Sequence[Mapping[str, Any]], out_dir: Path, title: str) -> None:
    """``out_dir/recovery.csv`` and ``recovery.md``."""
    from missions.compare import write_table

    write_table(rows, out_dir / "recovery.csv", out_dir / "recovery.md", title)


def read_recovery(out_dir: Path) -> list[dict[str, Any]]:
    """The rows of ``out_dir/recovery.csv`` (``recovery`` as a float, None where undefined)."""
    with open(out_dir / "recovery.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return [{**r, "recovery": float(r["recovery"]) if r["recovery"] else None} for r in rows]
