"""The predictor contract.

A predictor is fed every tracker output (:meth:`Predictor.update`, with the tracker's features for
visual predictors) and asked where the target will be at future frame indices
(:meth:`Predictor.predict`). Frame ``f`` is shown at world time ``f / fps``; :meth:`predict_at_time`
turns a world time into a (fractional) frame index.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import ClassVar

from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import Box, Prediction, TrackResult


class Predictor(ABC):
    #: registry id of this predictor kind
    name: ClassVar[str] = ""
    #: True when :meth:`update` needs the tracker's features
    requires_features: ClassVar[bool] = False

    def __init__(self, fps: float = 30.0) -> None:
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.fps = float(fps)

    @abstractmethod
    def reset(
        self, init_box: Box, frame_index: int = 0, image_size_px: tuple[int, int] | None = None
    ) -> None:
        """Forget the history; the target starts at ``init_box`` in ``frame_index``.

        ``image_size_px`` is (width, height), used by predictors that clip to the image.
        """

    @abstractmethod
    def update(self, result: TrackResult, features: TrackerFeatures | None = None) -> None:
        """Feed one tracker output (frames arrive in increasing ``frame_index``)."""

    @abstractmethod
    def predict(self, target_frames: Sequence[float]) -> list[Prediction]:
        """Forecast boxes for the given target frame indices (after the latest processed frame).

        Returns one :class:`Prediction` per target, in order. A predictor that cannot bridge a gap
        returns the latest tracker box with ``source=PredictionSource.TRACKER``.
        """

    def predict_at_time(self, t_s: float) -> Prediction:
        """Forecast the box at world time ``t_s`` (fractional frame ``t_s * fps``)."""
        return self.predict([t_s * self.fps])[0]
