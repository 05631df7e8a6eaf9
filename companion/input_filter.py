"""The boxes a learned predictor is given, smoothed first (``tracking.input_filter``).

PVT++'s P_M forecasts the target's motion and adds it to the latest tracker box, so the forecast
carries that box's noise: with the noise-free oracle P_M and the KF are within 0.1 px on the
manoeuvres at ~45 ms, with the network's boxes the KF leads by 0.1-2.3 px (docs/missions.md). With
``input_filter: kf`` each tracker result goes through the ``kf`` baseline's constant-velocity
filter first and the learned predictor is given the filter's box at that frame (its posterior)
instead of the raw one; its forecasts start from the smoothed box. ``kf`` is the companion's
default (on the manoeuvre grid and follow-car the learned predictors' mean CLE falls at every
latency, docs/missions.md); ``off`` gives it the tracker's boxes, as the paper's code does, and
``pvtpp bench`` keeps that protocol.
"""

from __future__ import annotations

import dataclasses

from pvtpp.predictors.base import Predictor, WrappedPredictor, declares_horizon
from pvtpp.predictors.kalman import KalmanPredictor
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import Box, PredictionSource, TrackResult

__all__ = ["INPUT_FILTERS", "FilteredInput", "with_input_filter"]

INPUT_FILTERS = ("off", "kf")


class FilteredInput(WrappedPredictor):
    """``inner`` fed the ``kf`` filter's box at each result's frame instead of the tracker's."""

    def __init__(self, inner: Predictor) -> None:
        super().__init__(inner)
        self.filter = KalmanPredictor(inner.fps)

    def reset(
        self, init_box: Box, frame_index: int = 0, image_size_px: tuple[int, int] | None = None
    ) -> None:
        self.filter.reset(init_box, frame_index, image_size_px)
        self.inner.reset(init_box, frame_index, image_size_px)

    def update(self, result: TrackResult, features: TrackerFeatures | None = None) -> None:
        self.filter.update(result)
        smoothed = self.filter.predict([float(result.frame_index)])[0]
        box = smoothed.box if smoothed.source == PredictionSource.PREDICTOR else result.box
        self.inner.update(dataclasses.replace(result, box=box, unclipped_box=None), features)


def with_input_filter(predictor: Predictor, mode: str) -> Predictor:
    """``predictor`` behind :class:`FilteredInput` for ``mode`` ``kf`` when it is a forecaster with
    a horizon (the learned ones); the KFs and ``none`` are left as they are."""
    if mode not in INPUT_FILTERS:
        raise ValueError(f"tracking.input_filter must be one of {INPUT_FILTERS}, got {mode!r}")
    if mode == "off" or not declares_horizon(predictor):
        return predictor
    return FilteredInput(predictor)
