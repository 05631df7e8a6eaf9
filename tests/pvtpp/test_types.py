import math

import numpy as np
import pytest

from pvtpp.types import Box, Prediction, PredictionSource, TrackResult


def _random_boxes(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-500.0, 4096.0, size=(n, 2))
    wh = rng.uniform(0.5, 2048.0, size=(n, 2))
    return np.concatenate([xy, wh], axis=1).astype(np.float32).astype(np.float64)


def test_conversions_round_trip_exactly_on_random_boxes():
    for row in _random_boxes(20_000):
        b = Box.from_xywh(row)
        assert Box.from_center(b.to_center()) == b
        assert Box.from_corners(b.to_corners()) == b
        assert b.to_xywh() == tuple(row)
        c = Box.from_center(row)
        assert Box.from_center(c.to_center()) == c
        assert c.to_center() == tuple(row)
        k = Box.from_corners(b.to_corners())
        assert k.to_corners() == b.to_corners()


def test_known_values():
    b = Box(10, 20, 30, 40)
    assert b.to_center() == (25.0, 40.0, 30.0, 40.0)
    assert b.to_corners() == (10.0, 20.0, 40.0, 60.0)
    assert Box.from_corners((0, 0, 4, 2)).area_px2 == 8.0


def test_iou_and_clip():
    a = Box(0, 0, 10, 10)
    assert a.iou(a) == 1.0
    assert a.iou(Box(5, 0, 10, 10)) == pytest.approx(50 / 150)
    assert a.iou(Box(20, 20, 5, 5)) == 0.0
    assert Box(-5, -5, 10, 10).clipped(100, 100) == Box(0, 0, 5, 5)
    assert Box(95, 0, 10, 10).clipped(100, 100).w_px == 5.0


def test_validity_and_errors():
    assert not Box(0, 0, math.nan, 1).is_valid()
    assert not Box(0, 0, -1, 1).is_valid()
    with pytest.raises(ValueError, match="frame 7"):
        Box(0, 0, 0, 1).validated("frame 7")
    with pytest.raises(ValueError, match="4 values"):
        Box.from_xywh([1, 2, 3])


def test_box_is_frozen():
    b = Box(1, 2, 3, 4)
    with pytest.raises(AttributeError):
        b.x_px = 5  # type: ignore[misc]


def test_track_result_checks_times():
    r = TrackResult(3, Box(0, 0, 1, 1), 0.9, t_start_s=0.1, t_done_s=0.15)
    assert r.latency_s == pytest.approx(0.05)
    with pytest.raises(ValueError, match="before"):
        TrackResult(3, Box(0, 0, 1, 1), 0.9, t_start_s=0.2, t_done_s=0.1)
    with pytest.raises(ValueError, match="finite"):
        TrackResult(3, Box(0, 0, 1, 1), 0.9, t_start_s=math.nan, t_done_s=0.1)


def test_prediction_offset():
    p = Prediction(target_frame=12, box=Box(0, 0, 1, 1), source=PredictionSource.PREDICTOR, based_on_frame=10)
    assert p.offset_frames == 2
