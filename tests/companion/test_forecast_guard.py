"""The forecast guard: a forecast that overshoots a turn is replaced by the tracker's box, and said so."""

from __future__ import annotations

import pytest

from companion.flight_records import FORECAST_GUARD_RECORD, guard_record
from companion.forecast_guard import ForecastGuardConfig, GuardedPredictor, with_guard
from pvtpp.records.flightlog import FlightLogWriter, read_flight_log
from pvtpp.types import Box, PredictionSource, TrackResult
from tests.companion.doubles import ConstantVelocityPredictor

SIZE = 20.0


def centre(k: int) -> tuple[float, float]:
    """A target moving right 20 px a result for 10 results, then turning straight down."""
    if k <= 10:
        return 100.0 + 20.0 * k, 200.0
    return 300.0, 200.0 + 20.0 * (k - 10)


def feed(guard: GuardedPredictor, upto: int) -> None:
    for k in range(1, upto + 1):
        cx, cy = centre(k)
        guard.update(TrackResult(2 * k, Box.from_center((cx, cy, SIZE, SIZE)), 1.0, 2 * k / 30, 2 * k / 30))


def make(**kw) -> GuardedPredictor:
    g = GuardedPredictor(ConstantVelocityPredictor(), ForecastGuardConfig(enabled=True, **kw))
    g.reset(Box.from_center((*centre(0), SIZE, SIZE)), 0)
    return g


def test_a_straight_track_uses_the_forecast():
    g = make()
    feed(g, 10)
    states = [d.state for d in g.take_decisions()]
    assert states == ["used"] * 10
    p = g.predict([22.0])[0]
    assert p.source == PredictionSource.PREDICTOR and p.box.cx_px == pytest.approx(320.0)


def test_an_overshooting_forecast_falls_back_to_the_tracker_box_and_is_logged(tmp_path):
    g = make(blend_error=0.5, fallback_error=1.0, recover_updates=3)
    feed(g, 11)  # the first result after the turn: the forecast said 20 px right, it went 20 px down
    d = g.take_decisions()[-1]
    assert d.frame_index == 22 and d.state == "fallback"
    assert d.error > d.hold_error  # holding the last box would have been nearer than the forecast
    p = g.predict([23.0])[0]
    assert p.source == PredictionSource.TRACKER
    assert (p.box.cx_px, p.box.cy_px) == pytest.approx(centre(11))  # the newest tracker box
    # the fallback holds while the new straight line is learnt, then the forecast is used again
    feed_more = [centre(k) for k in range(12, 16)]
    for k, (cx, cy) in zip(range(12, 16), feed_more):
        g.update(TrackResult(2 * k, Box.from_center((cx, cy, SIZE, SIZE)), 1.0, 2 * k / 30, 2 * k / 30))
    assert [x.state for x in g.take_decisions()] == ["fallback", "fallback", "used", "used"]
    # the decision is a flight-log record of its own, read back as one
    path = tmp_path / "flight.jsonl"
    w = FlightLogWriter(path, {"fps": 30.0})
    w.write_record(FORECAST_GUARD_RECORD, guard_record(d))
    w.close()
    recs = [r for r in read_flight_log(path).other_records if r.get("type") == FORECAST_GUARD_RECORD]
    assert recs == [{"type": "forecast_guard", **guard_record(d)}]
    assert recs[0]["guard"] == "fallback" and recs[0]["frame_index"] == 22


def test_a_disagreement_between_the_thresholds_blends():
    # braking into a turn: 6 px right and 15 px down where the forecast said 20 px right (1.03 box
    # sizes off, holding 0.81): between blend_error 0.5 and fallback_error 1.5
    g = make(blend_error=0.5, fallback_error=1.5)
    feed(g, 10)
    g.take_decisions()
    g.update(TrackResult(22, Box.from_center((306.0, 215.0, SIZE, SIZE)), 1.0, 22 / 30, 22 / 30))
    d = g.take_decisions()[-1]
    assert d.state == "blended" and d.weight == pytest.approx((d.error - 0.5) / 1.0)
    p = g.predict([24.0])[0]
    forecast = g.inner.predict([24.0])[0].box
    assert p.box.cx_px == pytest.approx(forecast.cx_px + d.weight * (306.0 - forecast.cx_px))
    assert p.box.cy_px == pytest.approx(forecast.cy_px + d.weight * (215.0 - forecast.cy_px))


def test_thresholds_are_checked():
    with pytest.raises(ValueError, match="blend_error"):
        ForecastGuardConfig(blend_error=2.0, fallback_error=1.0)


def test_the_guard_stands_in_front_of_the_flights_predictor_only_when_enabled():
    cv = ConstantVelocityPredictor()
    assert with_guard(cv, "kf", ForecastGuardConfig()) is cv  # off by default
    on = ForecastGuardConfig(enabled=True)
    g = with_guard(cv, "pvtpp-m", on)
    assert isinstance(g, GuardedPredictor) and g.inner is cv and g.fps == cv.fps
    assert with_guard(cv, "none", on) is cv  # none's forecast is the tracker box already
