"""The latency recovery of a comparison: how much of what latency costs each predictor wins back.

For a run with predictor ``p`` at latency ``L``, ``recovery = (CLE_none - CLE_p) / (CLE_none -
CLE_zero)`` with ``CLE_none`` the mean CLE of ``none`` at ``L`` and ``CLE_zero`` that of the
zero-latency reference (``none`` at ``fixed_ms: 0``): 0 for ``none`` itself, 1 when the predictor
flies as well as without latency. It is undefined (null) when latency did not cost anything
(``CLE_none <= CLE_zero``) or a run has no mean CLE. ``DIR/recovery.md`` / ``.csv`` show it beside
mean CLE, DP@20, AUC, time in view, lost events and the wrong-object time
(:func:`missions.report.wrong_object_time`, recomputed from each run's files).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from missions.report import WrongObject, pair_frames, wrong_object_time
from missions.spec import MissionSpec

__all__ = [
    "RECOVERY_COLUMNS",
    "read_recovery",
    "recovery",
    "recovery_rows",
    "run_wrong_object",
    "write_recovery",
]

RECOVERY_COLUMNS = (
    "run",
    "predictor",
    "latency",
    "cle_mean_px",
    "recovery",
    "dp20",
    "auc",
    "target_in_view_ratio",
    "lost_events",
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


def run_wrong_object(out_dir: Path, summary: Mapping[str, Any]) -> WrongObject | None:
    """The wrong-object time of a flown run, from its ground truth and flight log over the frames
    its summary evaluated (the same pairing as the summary's); None without those files."""
    from missions.launch import FLIGHT_LOG, GROUND_TRUTH
    from missions.records import read_flight, read_truth
    from pvtpp.types import Box

    frames = summary.get("frames") or {}
    lo, hi = frames.get("eval_first"), frames.get("eval_last")
    truth_path, log_path = out_dir / GROUND_TRUTH, out_dir / FLIGHT_LOG
    if lo is None or hi is None or not truth_path.exists() or not log_path.exists():
        return None
    window = sorted(
        (t for t in read_truth(truth_path) if lo <= t.frame_index <= hi), key=lambda t: t.frame_index
    )
    records, forecasts = read_flight(log_path)
    acq = summary.get("acquisition")
    init_box = Box.from_xywh(acq["box_xywh"]) if acq else None
    return wrong_object_time(pair_frames(window, records, init_box, forecasts))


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
                "lost_events": s.get("lost_events"),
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
