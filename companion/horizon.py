"""Forecasts past the predictor's horizon: what the controller steers on when the latency is long.

A learned PVT++ predictor forecasts offsets 1…N frames after the latest processed frame (N = 12
heads for the shipped weights) and answers anything farther with the latest tracker box, as the
official code does. The companion asks further ahead than the benchmark does: the controller wants
the target where it will be when the setpoint takes effect (``tracking.actuation_delay_s``) and,
for the gimbal's feed-forward, ``control.gimbal.ff_dt_s`` later again. At the ~166 ms profile the
latest result's frame is 5-10 frames old when a new result is due, so about a third of the
feed-forward targets lie past frame 12: the far box jumped back to the stale tracker box, the
feed-forward rate pointed backwards and the camera trailed the car (measured: the target's median
distance from the image centre 14-45 px with ``pvtpp-m`` against 9-23 px with ``kf``, whose
constant velocity has no horizon).

:class:`HorizonExtension` wraps the flight's predictor (under the forecast guard, which still has
the last word) and gives a target past the horizon ``h``, instead of the tracker box,

* ``extend`` (the default): the centre continued from the latest box through the forecast at
  ``h`` at that forecast's mean rate, ``c(d) = c_0 + (c_h - c_0) * d / h``, for ``d`` up to
  ``max_factor * h`` (farther targets get the box at ``max_factor * h``); the size is the
  forecast's at ``h``;
* ``hold``: the forecast at ``h``, the farthest the network makes;
* ``tracker``: the latest tracker box (the predictor's own answer; no wrapper is built).

Measured (docs/missions.md, "Past the predictor's horizon"), ~166 ms, one flight per cell:
``extend`` and ``hold`` both keep the target about twice as near the image centre as the
tracker box did; the mean of the 20 manoeuvre cells' mean CLE (``pvtpp-m`` and ``pvtpp-mv``)
17.42 px with the tracker box, 14.19 with ``extend``, 14.88 with ``hold``; on the straight road
(``follow-car``, 15 s) ``pvtpp-m`` 3.37 / 3.30 / 3.76 px. At ~45 and ~71 ms no target of the
follow phase lies past the horizon and the flights are unchanged to the last digit.

Such a box has ``source = predictor`` (it is made from the predictor's forecast). Predictors with
no horizon (:meth:`pvtpp.predictors.base.Predictor.horizon_frames` None) pass through unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from pvtpp.fieldchecks import require_positive
from pvtpp.predictors.base import Predictor, WrappedPredictor, declares_horizon
from pvtpp.types import Box, Prediction, PredictionSource

__all__ = ["HORIZON_MODES", "HorizonConfig", "HorizonExtension", "with_horizon"]

HORIZON_MODES = ("extend", "hold", "tracker")


@dataclass(frozen=True)
class HorizonConfig:
    mode: Literal["extend", "hold", "tracker"] = "extend"
    #: ``extend`` continues at most this many horizons from the latest processed frame
    max_factor: float = 2.0

    def __post_init__(self) -> None:
        if self.mode not in HORIZON_MODES:
            raise ValueError(f"tracking.past_horizon.mode must be one of {HORIZON_MODES}, got {self.mode!r}")
        require_positive(self, "max_factor", where="tracking.past_horizon")
        if self.max_factor < 1.0:
            raise ValueError(f"tracking.past_horizon.max_factor must be >= 1, got {self.max_factor}")


class HorizonExtension(WrappedPredictor):
    """``inner`` with its targets past the horizon answered as the config says (module docstring)."""

    def __init__(self, inner: Predictor, config: HorizonConfig) -> None:
        super().__init__(inner)
        self.config = config
        #: targets answered past the horizon so far
        self.extended = 0

    def predict(self, target_frames: Sequence[float]) -> list[Prediction]:
        preds = self.inner.predict(target_frames)
        h = self.inner.horizon_frames()
        if h is None or h <= 0.0:
            return preds
        far = [
            i
            for i, p in enumerate(preds)
            if p.source == PredictionSource.TRACKER and p.target_frame - p.based_on_frame > h
        ]
        if not far:
            return preds
        base = preds[far[0]].based_on_frame
        edge, anchor = self.inner.predict([base + h, float(base)])
        if edge.source != PredictionSource.PREDICTOR or not (edge.box.is_finite() and anchor.box.is_finite()):
            return preds
        out = list(preds)
        c = self.config
        for i in far:
            p = preds[i]
            if c.mode == "hold":
                box = edge.box
            else:
                f = min(p.target_frame - base, c.max_factor * h) / h
                cx = anchor.box.cx_px + f * (edge.box.cx_px - anchor.box.cx_px)
                cy = anchor.box.cy_px + f * (edge.box.cy_px - anchor.box.cy_px)
                box = Box.from_center((cx, cy, edge.box.w_px, edge.box.h_px))
            out[i] = Prediction(p.target_frame, box, PredictionSource.PREDICTOR, base, edge.t_made_s)
            self.extended += 1
        return out


def with_horizon(predictor: Predictor, config: HorizonConfig) -> Predictor:
    """The predictor with :class:`HorizonExtension` in front, unless ``mode`` is ``tracker`` or the
    predictor has no horizon (its class keeps the contract's ``horizon_frames``: no limit)."""
    if config.mode == "tracker" or not declares_horizon(predictor):
        return predictor
    return HorizonExtension(predictor, config)
