"""Targets past the predictor's horizon: continued from the farthest forecast, not the stale tracker box."""

from __future__ import annotations

import pytest

import pvtpp
from companion.config import CompanionConfig
from companion.forecast_guard import ForecastGuardConfig, GuardedPredictor
from companion.horizon import HorizonConfig, HorizonExtension, with_horizon
from pvtpp.config import from_dict
from pvtpp.types import Box, PredictionSource, TrackResult

V = (6.0, -2.0)  # px per frame
STRIDE = 5  # a result every 5th frame (the ~166 ms profile)


def centre(f: float) -> tuple[float, float]:
    return 200.0 + V[0] * f, 300.0 + V[1] * f


def fed(predictor, results: int = 6):
    """``predictor`` reset at frame 0 and fed a constant-velocity track every STRIDE frames."""
    predictor.reset(Box.from_center((*centre(0), 40.0, 30.0)), 0)
    for k in range(1, results + 1):
        f = STRIDE * k
        t = (f + STRIDE) / 30.0  # done when the next result's frame is shown
        predictor.update(TrackResult(f, Box.from_center((*centre(f), 40.0, 30.0)), 1.0, t, t))
    return predictor


def test_pvtpp_m_declares_its_horizon_and_answers_past_it_with_the_tracker_box():
    m = pvtpp.load_predictor("pvtpp-m")
    m.reset(Box.from_center((*centre(0), 40.0, 30.0)), 0)
    assert m.horizon_frames() == 0.0  # nothing forecast before the first motions
    fed(m)
    assert m.horizon_frames() == 12.0
    near, far = m.predict([30.0 + 12.0, 30.0 + 18.0])
    assert near.source == PredictionSource.PREDICTOR
    assert far.source == PredictionSource.TRACKER and far.box.cx_px == pytest.approx(centre(30)[0])
    assert pvtpp.load_predictor("kf").horizon_frames() is None  # a KF extrapolates to any offset


def test_extend_the_default_continues_the_line_past_the_horizon_up_to_max_factor():
    m = fed(HorizonExtension(pvtpp.load_predictor("pvtpp-m"), HorizonConfig()))
    latest = 30
    inside, edge, past, capped = m.predict([latest + 6.0, latest + 12.0, latest + 18.0, latest + 40.0])
    assert inside.box == m.inner.predict([latest + 6.0])[0].box  # within the horizon: untouched
    for p, d in ((edge, 12.0), (past, 18.0), (capped, 24.0)):
        assert p.source == PredictionSource.PREDICTOR and p.based_on_frame == latest
        x, y = centre(latest + d)
        assert abs(p.box.cx_px - x) < 1.5 and abs(p.box.cy_px - y) < 1.5, (d, p.box)
    # the stale tracker box would have been 108 px behind at 18 frames
    assert past.box.cx_px - centre(latest)[0] == pytest.approx(
        18.0 / 12.0 * (edge.box.cx_px - centre(latest)[0])
    )
    assert (past.box.w_px, past.box.h_px) == (edge.box.w_px, edge.box.h_px)
    assert m.extended == 2


def test_hold_gives_the_farthest_forecast():
    m = fed(HorizonExtension(pvtpp.load_predictor("pvtpp-m"), HorizonConfig(mode="hold")))
    edge, past = m.predict([42.0, 50.0])
    assert past.box == edge.box and past.source == PredictionSource.PREDICTOR
    assert abs(edge.box.cx_px - centre(42)[0]) < 1.0  # P_M's forecast at its horizon, on the line
    assert m.extended == 1


def test_the_guard_in_front_still_falls_back_to_the_tracker_box():
    inner = HorizonExtension(pvtpp.load_predictor("pvtpp-m"), HorizonConfig())
    g = GuardedPredictor(inner, ForecastGuardConfig(enabled=True, blend_error=0.4, fallback_error=0.8))
    fed(g)
    assert g.predict([48.0])[0].source == PredictionSource.PREDICTOR
    # the car stops dead: the next result is far behind the forecast, the guard falls back
    g.update(TrackResult(35, Box.from_center((*centre(30), 40.0, 30.0)), 1.0, 40 / 30, 40 / 30))
    assert g.state == "fallback"
    p = g.predict([53.0])[0]
    assert p.source == PredictionSource.TRACKER and p.box.cx_px == pytest.approx(centre(30)[0])


def test_with_horizon_wraps_only_predictors_with_a_horizon():
    kf, none, m = (pvtpp.load_predictor(n) for n in ("kf", "none", "pvtpp-m"))
    assert with_horizon(kf, HorizonConfig()) is kf and with_horizon(none, HorizonConfig()) is none
    assert isinstance(with_horizon(m, HorizonConfig()), HorizonExtension)
    assert with_horizon(m, HorizonConfig(mode="tracker")) is m


def test_the_config_section_is_checked():
    assert CompanionConfig().tracking.past_horizon == HorizonConfig(mode="extend", max_factor=2.0)
    with pytest.raises(ValueError, match="past_horizon.mode"):
        HorizonConfig(mode="far")
    with pytest.raises(ValueError, match="max_factor"):
        HorizonConfig(max_factor=0.5)
    with pytest.raises(Exception, match="reach"):
        from_dict(CompanionConfig, {"tracking": {"past_horizon": {"reach": 3}}})
