"""Plots a reader cannot misread (issue 17, finding 10): every series its own colour and line
style, legend values that say what they are, axes from 0, titles from the data. The tests look
at the plotted artists, not at pixels."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_rgba

import pvtpp.bench.plots as plots
from pvtpp.bench.metrics import PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS
from tests.figures import captured_figures


def _dashes(line) -> str:
    """A line's style as drawn: the named style and its dash pattern (no public getter)."""
    return f"{line.get_linestyle()} {line._unscaled_dash_pattern}"


@pytest.fixture
def figures(monkeypatch):
    """The figures the plot functions would save, kept open for the test."""
    with captured_figures(monkeypatch) as figs:
        yield figs


def _report(n: int, dataset: str = "DTB70") -> dict:
    sig = [0.0, 0.5, 1.0]
    trackers = {}
    for i in range(n):
        level = 0.96 + 0.001 * i  # close values: an auto-zoomed axis would show 0.96-1.04
        trackers[f"t{i:02d}"] = {
            "auc": [level] * 3,
            "dp": [level] * 3,
            "mAUC": level,
            "mDP": level,
            "sequences": {"a": {}, "b": {}},
            "success_curve": [np.full(len(SUCCESS_THRESHOLDS), level).tolist()] * 3,
            "precision_curve": [np.full(len(PRECISION_THRESHOLDS), level).tolist()] * 3,
            "attributes": {},
        }
    return {"fps": 30.0, "sigmas": sig, "dataset": dataset, "trackers": trackers}


@pytest.mark.parametrize("n", [1, 4, 12, 25])
def test_series_styles_differ_in_colour_and_in_line_style(n):
    styles = plots.series_styles(n)
    assert len(styles) == n
    assert len({tuple(np.round(s["color"], 6)) for s in styles}) == n
    assert len({str(s["linestyle"]) for s in styles}) == n


def test_elae_plot_of_12_trackers(figures, tmp_path):
    plots.plot_elae(_report(12), tmp_path / "e.png")
    (fig,) = figures
    assert fig._suptitle.get_text() == "e-LAE on DTB70: 2 sequences at 30 fps"
    for ax in fig.axes:
        lines = ax.get_lines()
        assert len(lines) == 12
        assert len({to_rgba(ln.get_color()) for ln in lines}) == 12
        assert len({_dashes(ln) for ln in lines}) == 12
        assert ax.get_ylim() == (0.0, 1.02)  # fractions: the whole 0-1 range, never zoomed
        assert ax.get_xlim()[0] == 0.0
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels[0] == "t11: mAUC 0.971, mDP 0.971"  # the values say what they are
    assert all(t.get_text().split(": ")[1].startswith("DP@20 ") for t in fig.axes[3].get_legend().get_texts())


def test_elae_title_comes_from_the_report(figures, tmp_path):
    plots.plot_elae(_report(2, dataset="flight-sim follow-car-v0 (DTB70 layout)"), tmp_path / "e.png")
    assert "flight-sim follow-car-v0" in figures[0]._suptitle.get_text()


def test_cle_plot_starts_at_zero_and_styles_every_series(figures, tmp_path):
    series = [plots.CleSeries(f"s{i}", [0, 1, 2], [30.0 + i, 31.0, 32.0]) for i in range(3)]
    plots.plot_cle(series, tmp_path / "c.png", title="CLE of run x")
    (fig,) = figures
    ax = fig.axes[0]
    assert ax.get_ylim()[0] == 0.0 and ax.get_title() == "CLE of run x"
    curves = [ln for ln in ax.get_lines() if ln.get_label().startswith("s")]
    assert len({ln.get_color() for ln in curves}) == 3
    assert len({_dashes(ln) for ln in curves}) == 3
