"""Plots like the paper's e-LAE figure (matplotlib, headless Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pvtpp.bench.metrics import PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS

__all__ = ["plot_elae"]


def plot_elae(report: dict[str, Any], path: str | Path, sigma_for_curves: float = 0.0) -> Path:
    """Four panels: AUC@La σ and DP@La σ over σ (legend ``[mAUC, mDP]``), and the success and
    precision plots at ``sigma_for_curves``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
