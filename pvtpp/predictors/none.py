"""``none``: no latency compensation; every forecast is the latest tracker box."""

from __future__ import annotations

from collections.abc import Sequence

from pvtpp.predictors.base import Predictor
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import Box, Prediction, PredictionSource, TrackResult


class NoPredictor(Predictor):
    """Returns the latest tracker output (or the init box before the first output) unchanged."""

    name = "none"

    def __init__(self, fps: float = 30.0) -> None:
        super().__init__(fps)
        self._box: Box | None = None
        self._frame = 0
        self._source = PredictionSource.INIT
        self._t_s = float("nan")

    def reset(
        self, init_box: Box, frame_index: int = 0, image_size_px: tuple[int, int] | None = None
    ) -> None:
        self._box = init_box.validated("init_box")
        self._frame = int(frame_index)
        self._source = PredictionSource.INIT
        self._t_s = float("nan")

    def update(self, result: TrackResult, features: TrackerFeatures | None = None) -> None:
        if self._box is None:
            raise RuntimeError("update() before reset()")
        if result.frame_index <= self._frame:
            raise ValueError(f"frame {result.frame_index} is not after the latest frame {self._frame}")
        self._box = result.box.validated(f"tracker box of frame {result.frame_index}")
        self._frame = result.frame_index
        self._source = PredictionSource.TRACKER
        self._t_s = result.t_done_s

    def predict(self, target_frames: Sequence[float]) -> list[Prediction]:
        if self._box is None:
            raise RuntimeError("predict() before reset()")
        return [Prediction(float(f), self._box, self._source, self._frame, self._t_s) for f in target_frames]
