"""Predictor safety: a forecast that disagrees with what the tracker then sees is not trusted.

:class:`GuardedPredictor` wraps the flight's predictor. When a tracker result for frame ``f``
arrives, before it is fed to the predictor, the guard asks the predictor what it would have said
for ``f`` (its forecast from the results before) and measures the **disagreement**: the distance
between that forecast's centre and the new box's centre, divided by the new box's size
(``sqrt(w h)``, at least ``min_size_px``). It measures the same for simply holding the previous
tracker box (what ``none`` would have said). The forecast is

* ``used`` while its disagreement is below ``blend_error``, or not larger than holding's;
* ``blended`` between ``blend_error`` and ``fallback_error``: the centre moves from the forecast
  towards the newest tracker box in proportion, ``w = (e - blend) / (fallback - blend)``;
* ``fallback`` from ``fallback_error`` on: the newest tracker box alone (``source = tracker``),
  and it stays so until ``recover_updates`` results in a row agreed again (a turn or a stop is
  not over after one good result).

The decision made on each result applies to every forecast until the next result, and is kept per
frame (:meth:`GuardedPredictor.take_decisions`) for the flight log's ``forecast_guard`` records.
Boxes are in the predictor's own coordinates (stabilised pixels where the pipeline stabilises).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pvtpp.fieldchecks import require_non_negative, require_positive
from pvtpp.predictors.base import Predictor, WrappedPredictor
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import Box, Prediction, PredictionSource, TrackResult

__all__ = ["GUARD_STATES", "ForecastGuardConfig", "GuardDecision", "GuardedPredictor", "with_guard"]

#: the values of a ``forecast_guard`` record's ``guard`` field
GUARD_STATES = ("used", "blended", "fallback")


@dataclass
class ForecastGuardConfig:
    """``tracking.forecast_guard`` (see the module docstring)."""

    enabled: bool = False
    blend_error: float = 0.5  # disagreement (box sizes) from which the forecast is blended
    fallback_error: float = 1.0  # from which the tracker's box is used alone
    recover_updates: int = 3  # agreeing results in a row before a fallback ends
    min_size_px: float = 8.0  # the smallest box size a disagreement is divided by

    def __post_init__(self) -> None:
        require_positive(self, "fallback_error", "min_size_px", where="tracking.forecast_guard")
        require_non_negative(self, "blend_error", "recover_updates", where="tracking.forecast_guard")
        if self.blend_error > self.fallback_error:
            raise ValueError(
                "tracking.forecast_guard: blend_error must not be above fallback_error "
                f"({self.blend_error:g} > {self.fallback_error:g})"
            )


@dataclass(frozen=True)
class GuardDecision:
    """What the guard decided on the result of ``frame_index``."""

    frame_index: int
    state: str  # one of GUARD_STATES
    error: float  # the forecast's disagreement (box sizes); NaN when there was nothing to compare
    hold_error: float  # holding the previous tracker box's disagreement
    weight: float  # the tracker box's share of the centre: 0 used, 1 fallback


class GuardedPredictor(WrappedPredictor):
    """``inner`` with the forecast guard in front (module docstring)."""

    def __init__(self, inner: Predictor, config: ForecastGuardConfig) -> None:
        super().__init__(inner)
        self.config = config
        self._decisions: list[GuardDecision] = []
        self._reset_state(None)

    def _reset_state(self, box: Box | None) -> None:
        self._last_box = box
        self._last_frame: int | None = None
        self._weight = 0.0
        self._state = "used"
        self._agree_run = 0

    @property
    def state(self) -> str:
        return self._state

    def reset(
        self, init_box: Box, frame_index: int = 0, image_size_px: tuple[int, int] | None = None
    ) -> None:
        self.inner.reset(init_box, frame_index, image_size_px)
        self._reset_state(init_box)
        self._last_frame = frame_index

    def _disagreement(self, a: Box, b: Box) -> float:
        size = max(math.sqrt(max(b.w_px, 0.0) * max(b.h_px, 0.0)), self.config.min_size_px)
        return a.center_distance_px(b) / size

    def update(self, result: TrackResult, features: TrackerFeatures | None = None) -> None:
        c = self.config
        err = hold = math.nan
        try:
            f = self.inner.predict([float(result.frame_index)])[0]
        except Exception:  # the inner predictor's own failure shows in its predict; judge nothing
            f = None
        if f is not None and f.box.is_finite() and result.box.is_finite():
            err = self._disagreement(f.box, result.box)
            if self._last_box is not None:
                hold = self._disagreement(self._last_box, result.box)
        worse_than_hold = not (err <= hold)  # NaN hold (nothing held): judged on err alone
        if math.isfinite(err) and err >= c.fallback_error and worse_than_hold:
            self._state, self._weight, self._agree_run = "fallback", 1.0, 0
        elif (
            math.isfinite(err)
            and err >= c.blend_error
            and worse_than_hold
            and c.fallback_error > c.blend_error
        ):
            self._agree_run = 0
            if self._state != "fallback":
                self._weight = (err - c.blend_error) / (c.fallback_error - c.blend_error)
                self._state = "blended"
        else:
            self._agree_run += 1
            if self._state != "fallback" or self._agree_run >= c.recover_updates:
                self._state, self._weight = "used", 0.0
        self._decisions.append(GuardDecision(result.frame_index, self._state, err, hold, self._weight))
        self._last_box = result.box
        self._last_frame = result.frame_index
        self.inner.update(result, features)

    def take_decisions(self) -> list[GuardDecision]:
        """The decisions made since the last call, oldest first."""
        out, self._decisions = self._decisions, []
        return out

    def predict(self, target_frames: Sequence[float]) -> list[Prediction]:
        preds = self.inner.predict(target_frames)
        w, last = self._weight, self._last_box
        if w <= 0.0 or last is None:
            return preds
        out = []
        for p in preds:
            if w >= 1.0 or not p.box.is_finite():
                box, src = last, PredictionSource.TRACKER
            else:
                cx = p.box.cx_px + w * (last.cx_px - p.box.cx_px)
                cy = p.box.cy_px + w * (last.cy_px - p.box.cy_px)
                box, src = Box.from_center((cx, cy, p.box.w_px, p.box.h_px)), p.source
            based = self._last_frame if self._last_frame is not None else p.based_on_frame
            out.append(Prediction(p.target_frame, box, src, based, p.t_made_s))
        return out


def with_guard(predictor: Predictor, predictor_id: str, config: ForecastGuardConfig) -> Predictor:
    """The flight's predictor: ``predictor`` behind the guard when it is enabled, as it is
    otherwise (and for ``none``, whose forecast is the tracker's box already)."""
    if not config.enabled or predictor_id.startswith("none"):
        return predictor
    return GuardedPredictor(predictor, config)
