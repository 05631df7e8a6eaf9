"""Kalman-filter baselines: ``kf``, ``pvt-dual-kf`` and ``kf-learned``.

The constant-velocity filter of the streaming-perception toolkit, as the PVT++ code uses it:

* state ``x = [l, t, w, h, vl, vt, vw, vh]`` (top-left, size and their per-frame velocities),
  float64; observation ``H = [I4 0]``;
* transition ``F = I8`` with ``F[i, i+4] = dt`` (frames since the last update), process noise
  ``Q = dt² · diag(q)``, measurement noise ``R = diag(r)``, initial covariance ``P0 = diag(p0)``
  (official: q = 1, r = 10, p0 = 100);
* at each tracker output: predict to its frame, gate the measurement by IoU ≥ 0.3 with the
  forecast; if gated, update, otherwise restart from the measurement with zero velocity and P0;
* forecast ``d`` frames ahead: ``x[:4] + d · x[4:]`` (covariance not propagated), clipped to the
  image; if the clipped box's integer area is below 75 px² the latest tracker box is used.

``pvt-dual-kf`` (PVT, 2021) adds the "pre-forecaster": the same filter forecasts the box of the frame
the tracker is about to process, which trackers that accept a search centre use to recentre the
search region (:meth:`DualKalmanPredictor.pre_forecast`); its post-forecaster is the filter above.

``kf-learned`` (KF† in the paper) is the same filter with the diagonals ``q``, ``r``, ``p0`` learned by
back-propagation through the filter on the training trajectories
(:class:`pvtpp.train.actors.KalmanModule` and :class:`~pvtpp.train.actors.KalmanActor`, trained by
``pvtpp train`` with ``net.kind: kalman``).

``kf-joint`` (KF‡ in the paper) is the same filter with its diagonals learned jointly with the
tracker, as the paper's row (Backprop KF): the filter's measurements in training are the
tracker's own boxes on its search crops, differentiable through its RPN outputs, and the loss
reaches the tracker's neck and head when they train (:mod:`pvtpp.train.kalman_joint`,
``net.kind: kalman-joint``). The shipped diagonals were trained with the default tracker frozen.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pvtpp.predictors.base import Predictor
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import Box, Prediction, PredictionSource, TrackResult

__all__ = [
    "DualKalmanPredictor",
    "JointKalmanPredictor",
    "KalmanParams",
    "KalmanPredictor",
    "LearnedKalmanPredictor",
]

log = logging.getLogger(__name__)

DEFAULT_LEARNED_PATH = Path(__file__).parent / "weights" / "kf_learned.pt"
DEFAULT_JOINT_PATH = Path(__file__).parent / "weights" / "kf_joint.pt"


@dataclass(frozen=True)
class KalmanParams:
    """Diagonals of the noise matrices (Q is ``dt² · diag(q_diag)``) and the gating/clean-up rules."""

    q_diag: tuple[float, ...] = (1.0,) * 8
    r_diag: tuple[float, ...] = (10.0,) * 4
    p0_diag: tuple[float, ...] = (100.0,) * 8
    iou_gate: float = 0.3
    min_area_px2: float = 75.0

    def __post_init__(self) -> None:
        for name, n in (("q_diag", 8), ("r_diag", 4), ("p0_diag", 8)):
            vals = tuple(float(v) for v in getattr(self, name))
            if len(vals) != n or not all(np.isfinite(v) and v > 0 for v in vals):
                raise ValueError(f"KalmanParams.{name}: needs {n} finite positive values, got {vals}")
            object.__setattr__(self, name, vals)


class KalmanPredictor(Predictor):
    """``kf``: the constant-velocity Kalman filter baseline (see the module docstring)."""

    name = "kf"

    def __init__(self, fps: float = 30.0, params: KalmanParams | None = None) -> None:
        super().__init__(fps)
        self.params = params or KalmanParams()
        self._q = np.diag(self.params.q_diag)
        self._r = np.diag(self.params.r_diag)
        self._p0 = np.diag(self.params.p0_diag)
        self._x: np.ndarray | None = None
        self._p = self._p0.copy()
        self._frame = 0
        self._box: Box | None = None
        self._t_s = float("nan")
        self._n_updates = 0
        self._image_size: tuple[int, int] | None = None

    # ----- filter steps -----------------------------------------------------------------------------
    @staticmethod
    def _state(box: Box) -> np.ndarray:
        return np.array([*box.to_xywh(), 0.0, 0.0, 0.0, 0.0], dtype=np.float64)

    def _predict_state(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        f = np.eye(8)
        f[range(4), range(4, 8)] = dt
        assert self._x is not None
        return f @ self._x, f @ self._p @ f.T + self._q * (dt * dt)

    def reset(
        self, init_box: Box, frame_index: int = 0, image_size_px: tuple[int, int] | None = None
    ) -> None:
        self._box = init_box.validated("init_box")
        self._x = self._state(self._box)
        self._p = self._p0.copy()
        self._frame = int(frame_index)
        self._t_s = float("nan")
        self._n_updates = 0
        self._image_size = image_size_px

    def update(self, result: TrackResult, features: TrackerFeatures | None = None) -> None:
        if self._x is None:
            raise RuntimeError("update() before reset()")
        box = result.box.validated(f"tracker box of frame {result.frame_index}")
        dt = result.frame_index - self._frame
        if dt <= 0:
            raise ValueError(f"frame {result.frame_index} is not after the latest frame {self._frame}")
        x, p = self._predict_state(float(dt))
        z = np.asarray(box.to_xywh(), dtype=np.float64)
        forecast = Box(*x[:4])
        if forecast.w_px > 0 and forecast.h_px > 0 and forecast.iou(box) >= self.params.iou_gate:
            s = p[:4, :4] + self._r
            k = p[:, :4] @ np.linalg.inv(s)
            x = x + k @ (z - x[:4])
            p = p - k @ p[:4]
            self._x, self._p = x, p
        else:
            log.debug("frame %d: measurement outside the IoU gate, filter restarted", result.frame_index)
            self._x = self._state(box)
            self._p = self._p0.copy()
        self._frame = result.frame_index
        self._box = box
        self._t_s = result.t_done_s
        self._n_updates += 1

    def _forecast(self, offset_frames: float) -> Box | None:
        assert self._x is not None
        ltwh = self._x[:4] + offset_frames * self._x[4:]
        left, top, w, h = (float(v) for v in ltwh)
        if not (w > 0 and h > 0):
            return None
        right, bottom = left + w, top + h
        if self._image_size is not None:
            iw, ih = self._image_size
            left, right = min(max(left, 0.0), iw), min(max(right, 0.0), iw)
            top, bottom = min(max(top, 0.0), ih), min(max(bottom, 0.0), ih)
        w, h = right - left, bottom - top
        if int(w) * int(h) < self.params.min_area_px2:
            return None
        return Box(left, top, w, h)

    def predict(self, target_frames: Sequence[float]) -> list[Prediction]:
        if self._box is None:
            raise RuntimeError("predict() before reset()")
        out = []
        for target in target_frames:
            target = float(target)
            fallback = PredictionSource.INIT if self._n_updates == 0 else PredictionSource.TRACKER
            box = self._forecast(target - self._frame) if self._n_updates > 0 else None
            if box is None:
                out.append(Prediction(target, self._box, fallback, self._frame, self._t_s))
            else:
                out.append(Prediction(target, box, PredictionSource.PREDICTOR, self._frame, self._t_s))
        return out

    @property
    def state(self) -> np.ndarray:
        """A copy of the filter state ``[l, t, w, h, vl, vt, vw, vh]``."""
        if self._x is None:
            raise RuntimeError("no state before reset()")
        return self._x.copy()


class DualKalmanPredictor(KalmanPredictor):
    """``pvt-dual-kf``: the 2021 PVT pre-forecaster (search-region hint) plus post-forecaster."""

    name = "pvt-dual-kf"

    def pre_forecast(self, frame_index: int) -> Box | None:
        if self._x is None:
            raise RuntimeError("pre_forecast() before reset()")
        if self._n_updates == 0:
            return self._box
        return self._forecast(frame_index - self._frame) or self._box


class LearnedKalmanPredictor(KalmanPredictor):
    """``kf-learned`` (KF†): the Kalman filter with noise diagonals learned on training data.

    ``checkpoint`` defaults to the shipped ``weights/kf_learned.pt`` (written by
    ``pvtpp train --config pvtpp/predictors/weights/kf_learned.yaml``).
    """

    name = "kf-learned"
    default_checkpoint = DEFAULT_LEARNED_PATH

    def __init__(self, fps: float = 30.0, checkpoint: str | Path | None = None) -> None:
        from pvtpp.predictors.loading import read_kalman_checkpoint

        path = Path(checkpoint) if checkpoint is not None else self.default_checkpoint
        super().__init__(fps, read_kalman_checkpoint(path))
        self.checkpoint_path = path


class JointKalmanPredictor(LearnedKalmanPredictor):
    """``kf-joint`` (KF‡): the Kalman filter with noise diagonals learned jointly with the tracker.

    ``checkpoint`` defaults to the shipped ``weights/kf_joint.pt`` (written by
    ``pvtpp train --config pvtpp/predictors/weights/kf_joint.yaml``).
    """

    name = "kf-joint"
    default_checkpoint = DEFAULT_JOINT_PATH
