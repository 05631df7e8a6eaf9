"""Kalman baselines: the filter equations, gating, clean-up and the dual-KF search hint."""

import numpy as np
import pytest

import pvtpp
from pvtpp.predictors.kalman import KalmanParams, KalmanPredictor
from pvtpp.predictors.loading import CheckpointError
from pvtpp.types import Box, PredictionSource, TrackResult


def _r(f, box):
    return TrackResult(f, box, 1.0, f / 30, f / 30)


def test_one_update_by_hand():
    kf = KalmanPredictor()
    kf.reset(Box(100, 50, 40, 20), 0, (640, 480))
    z = np.array([104.0, 52.0, 40.0, 20.0])
    kf.update(_r(2, Box(*z)))
    # by hand: predict dt=2 from zero velocity, then a standard update with R = 10 I
    F = np.eye(8)
    F[range(4), range(4, 8)] = 2
    P = F @ (100 * np.eye(8)) @ F.T + 4 * np.eye(8)
    x = np.array([100.0, 50, 40, 20, 0, 0, 0, 0])
    K = P[:, :4] @ np.linalg.inv(P[:4, :4] + 10 * np.eye(4))
    x = x + K @ (z - x[:4])
    np.testing.assert_allclose(kf.state, x)
    (p,) = kf.predict([5])
    np.testing.assert_allclose(p.box.to_xywh(), x[:4] + 3 * x[4:])
    assert p.source == PredictionSource.PREDICTOR and p.based_on_frame == 2


def test_gate_restarts_with_zero_velocity():
    kf = KalmanPredictor()
    kf.reset(Box(100, 100, 30, 30), 0)
    for f in range(1, 6):
        kf.update(_r(f, Box(100 + 3 * f, 100, 30, 30)))
    assert kf.state[4] > 2.0
    kf.update(_r(6, Box(400, 300, 30, 30)))  # IoU 0 with the forecast
    np.testing.assert_array_equal(kf.state, [400, 300, 30, 30, 0, 0, 0, 0])
    (p,) = kf.predict([9])
    assert p.box == Box(400, 300, 30, 30)


def test_clipping_and_small_area_fallback():
    kf = KalmanPredictor()
    kf.reset(Box(560, 100, 40, 40), 0, (640, 480))
    for f in range(1, 8):
        kf.update(_r(f, Box(560 + 5 * f, 100, 40, 40)))
    near, far = kf.predict([8, 30])
    assert near.box.x_px + near.box.w_px <= 640.0 + 1e-9 and near.source == PredictionSource.PREDICTOR
    # far ahead the box leaves the image: the clipped area is < 75 px², the tracker box is used
    assert far.source == PredictionSource.TRACKER and far.box == Box(595, 100, 40, 40)


def test_dual_kf_hint_and_plain_kf_none():
    dual = pvtpp.load_predictor("pvt-dual-kf")
    plain = pvtpp.load_predictor("kf")
    for p in (dual, plain):
        p.reset(Box(100, 100, 30, 30), 0)
    assert dual.pre_forecast(1) == Box(100, 100, 30, 30)
    for f in range(1, 6):
        for p in (dual, plain):
            p.update(_r(f, Box(100 + 4 * f, 100, 30, 30)))
    hint = dual.pre_forecast(8)
    assert hint is not None and abs(hint.x_px - 132) < 1.0
    assert plain.pre_forecast(8) is None


def test_learned_kf_loads_its_noise_and_rejects_bad_files(tmp_path):
    kf = pvtpp.load_predictor("kf-learned")
    assert kf.params != KalmanParams()
    import torch

    bad = tmp_path / "kf.pt"
    torch.save(
        {"format": "pvtpp.kalman", "q_diag": [1.0] * 8, "r_diag": [-1.0] * 4, "p0_diag": [1.0] * 8}, bad
    )
    with pytest.raises(CheckpointError, match="r_diag: needs 4 finite positive values"):
        pvtpp.load_predictor(bad)
    torch.save({"format": "pvtpp.kalman", "q_diag": [1.0] * 8}, bad)
    with pytest.raises(CheckpointError, match="lacks 'r_diag'"):
        pvtpp.load_predictor("kf-learned", checkpoint=bad)


def test_the_module_docs_name_only_what_exists():
    # kalman.py once pointed KF† at pvtpp.train.kalman_fit, which never existed
    import importlib
    import re

    import pvtpp.predictors.kalman as mod

    refs = re.findall(r":(?:mod|class|func|meth):`~?(pvtpp(?:\.\w+)+)`", mod.__doc__)
    assert "pvtpp.train.actors.KalmanModule" in refs
    for ref in refs:
        parts = ref.split(".")
        for cut in range(len(parts), 0, -1):  # the longest importable module prefix, then attributes
            try:
                obj = importlib.import_module(".".join(parts[:cut]))
            except ModuleNotFoundError:
                continue
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
            break
        else:
            raise AssertionError(f"{ref} does not exist")
