"""The same contract checks over every registered predictor."""

import pytest
import torch

from pvtpp.predictors.base import Predictor
from pvtpp.registries import PREDICTORS
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import Box, Prediction, PredictionSource, TrackResult


@pytest.mark.parametrize("pid", PREDICTORS.ids())
def test_predictor_contract(pid):
    pred = PREDICTORS.load(pid)(fps=30.0)
    assert isinstance(pred, Predictor) and pred.name == pid
    with pytest.raises(RuntimeError):
        pred.predict([1])
    pred.reset(Box(200, 150, 50, 40), 0, (640, 480))
    (first,) = pred.predict([1])
    assert first.source == PredictionSource.INIT and first.box == Box(200, 150, 50, 40)
    gen = torch.Generator().manual_seed(0)
    template = torch.randn(1, 256, 7, 7, generator=gen)
    for i, f in enumerate((2, 4, 5, 7, 9)):
        feats = None
        if pred.requires_features:
            feats = TrackerFeatures(template if i == 0 else None, torch.randn(1, 256, 31, 31, generator=gen))
        pred.update(TrackResult(f, Box(200 + 3 * f, 150 - f, 50, 40), 0.9, f / 30, (f + 1.5) / 30), feats)
    targets = [10, 11, 12.5, 9]
    out = pred.predict(targets)
    assert len(out) == len(targets)
    for t, p in zip(targets, out):
        assert isinstance(p, Prediction) and p.target_frame == t and p.based_on_frame == 9
        assert p.box.is_valid()
        assert p.t_made_s == pytest.approx(10.5 / 30)
    assert pred.predict_at_time(11 / 30).box == out[1].box
    with pytest.raises(ValueError):
        pred.update(TrackResult(9, Box(1, 1, 5, 5), 1.0, 0.3, 0.3), None)
    hint = pred.pre_forecast(11)
    assert hint is None or hint.is_valid()
