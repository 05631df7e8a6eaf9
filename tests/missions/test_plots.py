"""The missions' plots and progress (issue 17, finding 10): the trajectory of the follow phase
only, comparison bars told apart in colour and fill, the sweep's grid drawn, every axis from 0,
and progress in simulated seconds during the follow phase. Artists are checked, not pixels."""

from __future__ import annotations

import pytest
from matplotlib.colors import to_rgba

import missions.report as report
from missions.compare import plot_comparison
from missions.flight import FollowProgress
from missions.sweep import plot_sweep
from pvtpp.records.mission import FrameTruth
from pvtpp.types import Box
from tests.figures import captured_figures


@pytest.fixture
def figures(monkeypatch):
    with captured_figures(monkeypatch, report) as figs:
        yield figs


def _truth(n: int) -> list[FrameTruth]:
    # frames 0-9 climb and 30-39 land far away: only 10-29 are the follow phase
    out = []
    for i in range(n):
        north = 1000.0 if (i < 10 or i >= 30) else float(i)
        out.append(
            FrameTruth(i, i / 30, Box(1, 1, 5, 5), "IN_VIEW", 1.0, (float(i), 0.0, 0.0), (north, 5.0, -20.0))
        )
    return out


def test_trajectory_is_the_follow_phase_only(figures, tmp_path):
    report.plot_trajectories(_truth(40), tmp_path / "t.png", "follow-car: none @ 45ms", frames=(10, 29))
    ax = figures[0].axes[0]
    target, vehicle = ax.get_lines()[:2]
    assert list(target.get_ydata()) == [float(i) for i in range(10, 30)]
    assert max(vehicle.get_ydata()) == 29.0  # the climb and the landing (north 1000) are left out
    assert "follow phase" in ax.get_title() and "frames 10-29" in ax.get_title()
    assert to_rgba(target.get_color()) != to_rgba(vehicle.get_color())
    assert target.get_linestyle() != vehicle.get_linestyle()


def _rows():
    rows = []
    for lat in ("45ms", "90ms"):
        for p, gain in (("none", 0.0), ("kf", 0.5), ("pvtpp-m", 0.8)):
            cle = 100.0 + (1 - gain) * (10 if lat == "45ms" else 20)
            rows.append(
                {"mission": "m", "predictor": p, "latency": lat, "cle_mean_px": cle, "dp20": 0.97, "auc": 0.6}
            )
    return rows


def test_comparison_bars_differ_in_colour_and_fill_and_start_at_zero(figures, tmp_path):
    plot_comparison(_rows(), tmp_path / "c.png", "m (scenario, seed 0)")
    for ax in figures[0].axes:
        bars = ax.patches
        assert len(bars) == 6
        assert len({to_rgba(b.get_facecolor()) for b in bars}) == 6
        assert len({b.get_hatch() for b in bars}) == 6
        assert ax.get_ylim()[0] == 0.0  # CLE 104-120 px is not drawn as a 0-16 px difference


def test_sweep_draws_its_grid(figures, tmp_path):
    rows = _rows() + [{**r, "mission": "m2"} for r in _rows()]
    plot_sweep(rows, tmp_path / "s.png", "sweep: 12 runs")
    fig = figures[0]
    assert fig._suptitle.get_text() == "sweep: 12 runs"
    assert len(fig.axes) == 4  # 2 missions x (mean CLE, DP@20)
    for ax in fig.axes:
        lines = ax.get_lines()
        assert [ln.get_label() for ln in lines] == ["none", "kf", "pvtpp-m"]
        assert len({to_rgba(ln.get_color()) for ln in lines}) == 3
        assert len({ln.get_linestyle() for ln in lines}) == 3
        assert [t.get_text() for t in ax.get_xticklabels()] == ["45ms", "90ms"]
        assert ax.get_ylim()[0] == 0.0
    assert fig.axes[0].get_title() == "m: mean CLE (px, lower is better)"
    assert list(fig.axes[0].get_lines()[0].get_ydata()) == [110.0, 120.0]


def test_follow_progress_in_simulated_seconds():
    p = FollowProgress("follow-car none@45ms", start_s=3.0, duration_s=15.0)
    lines = [p.update(3.0 + k / 30) for k in range(0, 15 * 30 + 31)]
    said = [x for x in lines if x is not None]
    assert said == [
        "follow-car none@45ms: follow 5.0 / 15 s simulated (33 %)",
        "follow-car none@45ms: follow 10.0 / 15 s simulated (67 %)",
        "follow-car none@45ms: follow 15.0 / 15 s simulated (100 %)",
    ]
    short = FollowProgress("x", 0.0, 2.0)
    assert [short.update(t) for t in (0.5, 1.0, 1.5, 2.0, 2.5)] == [
        None, "x: follow 1.0 / 2 s simulated (50 %)", None, "x: follow 2.0 / 2 s simulated (100 %)", None,
    ]  # fmt: skip
