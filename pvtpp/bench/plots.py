"""The plots: the paper's e-LAE figure and CLE over time (matplotlib, headless Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pvtpp.bench.metrics import PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS

__all__ = ["CleMarks", "CleSeries", "elae_title", "plot_cle", "plot_elae", "pyplot", "save", "series_styles"]

#: line styles beyond matplotlib's four named ones: dash patterns, each distinct
_NAMED_STYLES = ("-", "--", "-.", ":")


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


def series_styles(n: int) -> list[dict[str, Any]]:
    """``n`` plot styles (``color`` and ``linestyle`` keyword arguments), no two sharing either: a
    reader can tell every series apart in colour and in grey print. Colours: tab10 up to 10,
    tab20 up to 20, then evenly spaced hues; line styles: the four named ones, then dash patterns."""
    import matplotlib

    if n <= 10:
        colors = [matplotlib.colormaps["tab10"](i) for i in range(n)]
    elif n <= 20:
        tab20 = matplotlib.colormaps["tab20"]
        colors = [tab20(2 * i if i < 10 else 2 * (i - 10) + 1) for i in range(n)]  # dark ones first
    else:
        colors = [matplotlib.colormaps["hsv"](i / n) for i in range(n)]
    styles: list[Any] = list(_NAMED_STYLES[:n])
    styles += [(0, (1.0 + 0.5 * i, 1.5, 1.0, 1.5)) for i in range(n - len(styles))]
    return [{"color": c, "linestyle": ls} for c, ls in zip(colors, styles)]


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
    for s, style in zip(series, series_styles(len(series))):
        t = np.asarray(s.t_s, dtype=float)
        c = np.asarray(s.cle_px, dtype=float)
        ok = np.isfinite(c)
        ax.plot(t[ok], c[ok], lw=1.0, label=s.label, **style)
    for m in marks:
        if len(m.t_s):
            ax.scatter(m.t_s, np.zeros(len(m.t_s)), marker=m.marker, color=m.color, label=m.label)
    ax.axhline(20.0, color="grey", ls=(0, (6, 3)), lw=0.8, label="20 px")
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("centre-location error (px)")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    return save(fig, path)


def elae_title(report: dict[str, Any]) -> str:
    """The figure's title, from the report: the dataset, its size, the frame rate."""
    n = max((len(t.get("sequences", {})) for t in report["trackers"].values()), default=0)
    what = report.get("dataset") or "unnamed dataset"
    return f"e-LAE on {what}: {n} sequences at {report.get('fps', 30):g} fps"


def plot_elae(report: dict[str, Any], path: str | Path, sigma_for_curves: float = 0.0) -> Path:
    """Four panels: AUC@La σ and DP@La σ over σ (legend: each tracker's mAUC and mDP, the means
    over σ), and the success and precision plots at ``sigma_for_curves`` (legend: AUC and DP@20).
    Every tracker has its own colour and line style; every axis starts at 0 and fractions end at 1;
    the title names the dataset of the report."""
    plt = pyplot()
    sig = np.asarray(report["sigmas"], dtype=float)
    k = int(np.argmin(np.abs(sig - sigma_for_curves)))
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    (a_auc, a_dp), (a_succ, a_prec) = axes
    items = sorted(report["trackers"].items(), key=lambda kv: -kv[1]["mAUC"])
    for (name, t), style in zip(items, series_styles(len(items))):
        label = f"{name}: mAUC {t['mAUC']:.3f}, mDP {t['mDP']:.3f}"
        a_auc.plot(sig, t["auc"], label=label, **style)
        a_dp.plot(sig, t["dp"], label=label, **style)
        succ = np.asarray(t["success_curve"])[k]
        prec = np.asarray(t["precision_curve"])[k]
        a_succ.plot(SUCCESS_THRESHOLDS, succ, label=f"{name}: AUC {succ.mean():.3f}", **style)
        a_prec.plot(PRECISION_THRESHOLDS, prec, label=f"{name}: DP@20 {prec[20]:.3f}", **style)
    a_auc.set(title="AUC@La σ", xlabel="permitted latency σ (frames)", ylabel="AUC")
    a_dp.set(title="DP@La σ", xlabel="permitted latency σ (frames)", ylabel="DP (20 px)")
    a_succ.set(title=f"Success plot, σ = {sig[k]:g}", xlabel="overlap threshold", ylabel="success rate")
    a_prec.set(
        title=f"Precision plot, σ = {sig[k]:g}", xlabel="location error threshold (px)", ylabel="precision"
    )
    for ax in axes.ravel():
        ax.set_ylim(0.0, 1.02)
        ax.set_xlim(left=0.0)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(elae_title(report))
    return save(fig, path)
