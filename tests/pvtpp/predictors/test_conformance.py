"""The same contract checks over every registered predictor:
:func:`pvtpp.predictors.conformance.check_predictor`, and that it catches broken predictors."""

import pytest

from pvtpp.predictors.conformance import ConformanceError, check_predictor
from pvtpp.predictors.none import NoPredictor
from pvtpp.registries import PREDICTORS
from pvtpp.types import PredictionSource


@pytest.mark.parametrize("pid", PREDICTORS.ids())
def test_predictor_contract(pid):
    check_predictor(pid)


class _Short(NoPredictor):
    def predict(self, target_frames):
        return super().predict(target_frames)[:-1]


class _Lenient(NoPredictor):
    def update(self, result, features=None):
        self._box, self._frame, self._t_s = result.box, result.frame_index, result.t_done_s
        self._source = PredictionSource.TRACKER  # accepts frames out of order


class _Early(NoPredictor):
    def predict(self, target_frames):
        if self._box is None:
            return []
        return super().predict(target_frames)


def test_check_predictor_catches_breaches():
    check_predictor(NoPredictor)
    check_predictor(NoPredictor(fps=30.0))
    for cls, what in [
        (_Short, "0 forecasts for 1 target"),
        (_Lenient, "not after the latest frame did not raise"),
        (_Early, "predict before reset did not raise"),
    ]:
        with pytest.raises(ConformanceError, match=what):
            check_predictor(cls)
