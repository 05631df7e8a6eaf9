"""The plots: the paper's e-LAE figure and CLE over time (matplotlib, headless Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pvtpp.bench.metrics import PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS

__all__ = ["CleMarks", "CleSeries", "plot_cle", "plot_elae", "pyplot", "save"]


def pyplot() -> Any:
    """matplotlib's pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig: Any, path: str | Path) -> Path:
    """Lay out, write (``dpi=110``, folders made) and close a figure."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
    return path


@dataclass(frozen=True)
class CleSeries:
    """One CLE curve: per-frame times (s) and CLE (px; non-finite values are left out)."""

    label: str
    t_s: Sequence[float]
    cle_px: Sequence[float]


@dataclass(frozen=True)
class CleMarks:
    """Frames marked on the time axis (e.g. target out of view, no estimate)."""

    label: str
    t_s: Sequence[float]
    marker: str
    color: str


def plot_cle(
    series: Sequence[CleSeries],
    path: str | Path,
    title: str = "CLE over time",
    marks: Sequence[CleMarks] = (),
    xlabel: str = "time (s)",
) -> Path:
    """CLE over time as a PNG: the curves, the 20 px line and the marked frames."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for s in series:
        t = np.asarray(s.t_s, dtype=float)
        c = np.asarray(s.cle_px, dtype=float)
        ok = np.isfinite(c)
        ax.plot(t[ok], c[ok], lw=1.0, label=s.label)
    for m in marks:
        if len(m.t_s):
            ax.scatter(m.t_s, np.zeros(len(m.t_s)), marker=m.marker, color=m.color, label=m.label)
    ax.axhline(20.0, color="grey", ls="--", lw=0.8, label="20 px")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("centre-location error (px)")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    return save(fig, path)


def plot_elae(report: dict[str, Any], path: str | Path, sigma_for_curves: float = 0.0) -> Path:
    """Four panels: AUC@La σ and DP@La σ over σ (legend ``[mAUC, mDP]``), and the success and
    precision plots at ``sigma_for_curves``."""
    plt = pyplot()
    sig = np.asarray(report["sigmas"], dtype=float)
    k = int(np.argmin(np.abs(sig - sigma_for_curves)))
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    (a_auc, a_dp), (a_succ, a_prec) = axes
    items = sorted(report["trackers"].items(), key=lambda kv: -kv[1]["mAUC"])
    for name, t in items:
        label = f"{name} [{t['mAUC']:.3f}, {t['mDP']:.3f}]"
        (line,) = a_auc.plot(sig, t["auc"], label=label)
        a_dp.plot(sig, t["dp"], label=label, color=line.get_color())
        succ = np.asarray(t["success_curve"])[k]
        prec = np.asarray(t["precision_curve"])[k]
        a_succ.plot(SUCCESS_THRESHOLDS, succ, label=f"{name} [{succ.mean():.3f}]", color=line.get_color())
        a_prec.plot(PRECISION_THRESHOLDS, prec, label=f"{name} [{prec[20]:.3f}]", color=line.get_color())
    ds = report.get("dataset") or ""
    a_auc.set(title=f"AUC@La σ {ds}", xlabel="permitted latency σ (frames)", ylabel="AUC")
    a_dp.set(title=f"DP@La σ {ds}", xlabel="permitted latency σ (frames)", ylabel="DP (20 px)")
    a_succ.set(title=f"Success plot, σ = {sig[k]:g}", xlabel="overlap threshold", ylabel="success rate")
    a_prec.set(
        title=f"Precision plot, σ = {sig[k]:g}", xlabel="location error threshold (px)", ylabel="precision"
    )
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return save(fig, path)
