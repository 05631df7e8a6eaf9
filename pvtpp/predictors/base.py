"""The predictor contract.

A predictor is fed every tracker output (:meth:`Predictor.update`, with the tracker's features for
visual predictors) and asked where the target will be at future frame indices
(:meth:`Predictor.predict`). Frame ``f`` is shown at world time ``f / fps``; :meth:`predict_at_time`
turns a world time into a (fractional) frame index.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

from pvtpp.fieldchecks import at_least, positive
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import Box, Prediction, TrackResult


class Predictor(ABC):
    #: registry id of this predictor kind
    name: ClassVar[str] = ""
    #: True when :meth:`update` needs the tracker's features
    requires_features: ClassVar[bool] = False
    #: the shipped weights file loaded when no checkpoint is given (None: no weights, or none
    #: shipped); read by :func:`pvtpp.predictors.shipped_weights` for every registered id
    default_checkpoint: ClassVar[Path | None] = None
    #: True when the network runs on torch and :meth:`use_device` moves it (``tracking.device``)
    runs_on_torch_device: ClassVar[bool] = False
    #: the weights file this instance loaded (None: none)
    checkpoint_path: Path | None = None

    def __init__(self, fps: float = 30.0) -> None:
        positive("fps", fps)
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

    def use_device(self, device: str) -> None:
        """Run the network on torch device ``device`` (``cpu`` or ``cuda``, from
        :func:`pvtpp.devices.resolve_device`), before the first :meth:`reset`. Only for
        predictors with ``runs_on_torch_device``."""
        raise NotImplementedError(f"predictor {self.name!r} does not run on a torch device")

    def pre_forecast(self, frame_index: int) -> Box | None:
        """Where the target should be in ``frame_index`` (the frame the tracker is about to process),
        for trackers that can centre their search region on it (the 2021 PVT "pre-forecaster").

        None (the default) means this predictor gives no such hint.
        """
        return None

    def horizon_frames(self) -> float | None:
        """The farthest offset, in frames after the latest processed frame, that :meth:`predict`
        forecasts now (targets beyond it get the latest tracker box); 0 when it forecasts nothing
        now. None (the default) means no limit: a model that extrapolates to any offset (the KFs)."""
        return None


def declares_horizon(predictor: Predictor) -> bool:
    """Whether ``predictor``'s class declares a horizon (overrides :meth:`Predictor.horizon_frames`,
    as the learned predictors and the wrappers in front of them do); the KFs and ``none`` keep the
    contract's "no limit"."""
    return type(predictor).horizon_frames is not Predictor.horizon_frames


class WrappedPredictor(Predictor):
    """A predictor in front of another (``inner``): the contract passed through, for wrappers that
    change only some of it (the companion's forecast guard and horizon extension)."""

    def __init__(self, inner: Predictor) -> None:
        super().__init__(inner.fps)
        self.inner = inner
        self.requires_features = inner.requires_features  # type: ignore[misc]
        self.name = inner.name  # type: ignore[misc]
        self.checkpoint_path = inner.checkpoint_path

    def reset(
        self, init_box: Box, frame_index: int = 0, image_size_px: tuple[int, int] | None = None
    ) -> None:
        self.inner.reset(init_box, frame_index, image_size_px)

    def update(self, result: TrackResult, features: TrackerFeatures | None = None) -> None:
        self.inner.update(result, features)

    def predict(self, target_frames: Sequence[float]) -> list[Prediction]:
        return self.inner.predict(target_frames)

    def pre_forecast(self, frame_index: int) -> Box | None:
        return self.inner.pre_forecast(frame_index)

    def horizon_frames(self) -> float | None:
        return self.inner.horizon_frames()


def official_target_offsets(gap_frames: int, num_heads: int, eta_frames: int = 2) -> list[int]:
    """The official "dynamic" schedule's forecast offsets after a tracker step of ``gap_frames``.

    When the tracker, free again, grabs a frame ``gap_frames`` after the previous one, the learned
    predictors forecast offsets ``gap … min(2·gap + eta, N)`` from the latest processed frame
    (empty when ``gap >= N``: that gap is not bridged).
    """
    at_least("gap_frames", gap_frames, 1)
    if gap_frames >= num_heads:
        return []
    return list(range(gap_frames, min(2 * gap_frames + eta_frames, num_heads) + 1))
