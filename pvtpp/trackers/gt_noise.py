"""``gt-noise``: an oracle tracker that reports the ground truth with configurable, seeded errors.

It stands in for a real tracker in benchmarks and tests where what matters is the timing (latency,
skipped frames, prediction), not the appearance model. It implements the :class:`Tracker` contract
and ignores the image content.

Side channel (documented, the only way it sees ground truth): the constructor takes the sequence's
ground truth, either an ``(N, 4)`` array of ``x, y, w, h`` rows or a callable
``frame_index -> Box | None``, and whoever runs it calls :meth:`GtNoiseTracker.set_frame_index`
with the index of the frame it is about to pass to ``init`` / ``track`` (the class attribute
``needs_frame_index = True`` tells runners to do so; the bench runner does). Without
``set_frame_index`` the frames are taken as consecutive (init frame 0, then 1, 2, ...). In a
flight, the companion builds it on the simulator's ground-truth stream and its pipeline tells it
each frame's index (:mod:`companion.factory`; refused where there is no such stream). Built
without ground truth (``load_tracker("gt-noise")``) it cannot see the target and repeats the init
box with score 0. ``checkpoint`` (the registry factories' common argument) may name a YAML file of
:class:`GtNoiseConfig`.

Errors, all drawn from ``numpy.random.default_rng([seed, frame_index])`` so the output for a
frame depends only on the seed, the frame and the frames processed before it:

* ``center_noise``: centre jitter, std as a fraction of the box size (per axis);
* ``size_noise``: log-normal size jitter, std of ``log(w)`` / ``log(h)``;
* ``drift``: a mean-reverting random walk of the centre (Ornstein-Uhlenbeck): std of its step per
  frame as a fraction of the box size, pulled back with time constant ``drift_frames`` frames;
* ``scale_error``: a constant multiplicative size bias (1.0: none), about the true centre;
* ``dropout_prob`` / ``dropout_frames``: chance per processed frame of losing the target; while
  lost (for ``dropout_frames`` frames) the tracker repeats its last box with score 0 and the
  drift is reset when it recovers.

Frames whose ground truth is missing or invalid (NaN, non-positive size) also repeat the last box
with score 0.

Re-detection (``can_redetect``, the companion's re-acquisition after LOST): :meth:`redetect`
offers the frame's ground-truth box with the same noise model (centre and size jitter, scale error;
no drift: a re-detection is a fresh look) as its one candidate wherever it is in the frame (the
oracle's search is the whole image), and no candidate while the target is hidden, out of view or
in a dropout (a searched frame draws a dropout as a tracked one does). The candidate's score is 1.0: the oracle's identity is certain, its box is not (the
rule that takes the target back judges the box's size and consistency as for any tracker).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, ClassVar, Optional, Union

import numpy as np

from pvtpp.fieldchecks import require_in_range, require_non_negative, require_positive
from pvtpp.trackers.base import Tracker
from pvtpp.types import Box, TrackerOutput

__all__ = ["GtNoiseConfig", "GtNoiseTracker"]


@dataclass(frozen=True)
class GtNoiseConfig:
    center_noise: float = 0.03
    size_noise: float = 0.03
    drift: float = 0.01
    drift_frames: float = 30.0
    scale_error: float = 1.0
    dropout_prob: float = 0.0
    dropout_frames: int = 15
    seed: int = 0

    def __post_init__(self) -> None:
        require_non_negative(self, "center_noise", "size_noise", "drift", where="gt-noise")
        require_positive(self, "drift_frames", "scale_error", where="gt-noise")
        require_in_range(self, "dropout_prob", 0, 1, where="gt-noise")
        if self.dropout_frames < 1:
            raise ValueError(f"gt-noise dropout_frames must be >= 1, got {self.dropout_frames}")


GroundTruth = Union[np.ndarray, Callable[[int], Optional[Box]]]  # typing forms: evaluated on 3.8 too


class GtNoiseTracker(Tracker):
    name = "gt-noise"
    #: runners must call set_frame_index(i) before init/track of frame i
    needs_frame_index = True
    #: runners construct it with the sequence's ground truth (the side channel)
    needs_ground_truth = True
    #: redetect() offers the ground-truth box (noisy) when the target is visible, nothing otherwise
    can_redetect = True
    #: the dataclass its YAML config loads into
    config_class: ClassVar[type] = GtNoiseConfig

    def __init__(
        self,
        ground_truth: GroundTruth | None = None,
        config: GtNoiseConfig | None = None,
        checkpoint: str | Path | None = None,
    ) -> None:
        if config is not None and checkpoint is not None:
            raise ValueError("gt-noise: give either config or checkpoint (a config YAML), not both")
        if checkpoint is not None:
            from pvtpp.config import load_config

            config = load_config(GtNoiseConfig, checkpoint)
        self.config = config or GtNoiseConfig()
        if ground_truth is None:
            self._gt_fn: Callable[[int], Box | None] = lambda i: None
        elif callable(ground_truth):
            self._gt_fn = ground_truth
        else:
            gt = np.asarray(ground_truth, dtype=np.float64)
            if gt.ndim != 2 or gt.shape[1] != 4:
                raise ValueError(f"gt-noise ground truth must be N x 4, got shape {gt.shape}")
            self._gt_fn = lambda i, gt=gt: Box.from_xywh(gt[i]) if 0 <= i < len(gt) else None
        self._frame: int | None = None
        self._last_frame = -1
        self._last_box: Box | None = None
        self._drift = np.zeros(2)
        self._lost_until = -1

    def set_frame_index(self, frame_index: int) -> None:
        """The side channel: the index of the frame passed to the next init/track call."""
        if frame_index < 0:
            raise ValueError(f"frame_index must be >= 0, got {frame_index}")
        self._frame = int(frame_index)

    def _take_frame(self, what: str) -> int:
        if self._frame is None:  # no side channel: consecutive frames
            return 0 if what == "init" else self._last_frame + 1
        f = self._frame
        self._frame = None
        return f

    def init(self, frame: np.ndarray, box: Box) -> None:
        f = self._take_frame("init")
        self._last_box = box.validated("gt-noise init box")
        self._last_frame = f
        self._drift = np.zeros(2)
        self._lost_until = -1

    def track(self, frame: np.ndarray) -> TrackerOutput:
        f = self._take_frame("track")
        if self._last_box is None:
            raise RuntimeError("gt-noise: track() before init()")
        if f <= self._last_frame:
            raise ValueError(f"gt-noise: frame {f} is not after the last processed frame {self._last_frame}")
        cfg = self.config
        gap = f - self._last_frame
        self._last_frame = f
        draws, u = self._frame_draws(f)
        if f < self._lost_until:
            return TrackerOutput(self._last_box, 0.0)
        gt = self._gt_fn(f)
        if gt is None or not gt.is_valid():
            return TrackerOutput(self._last_box, 0.0)
        if cfg.dropout_prob > 0 and u < cfg.dropout_prob:
            self._lost_until = f + cfg.dropout_frames
            self._drift = np.zeros(2)
            return TrackerOutput(self._last_box, 0.0)
        size = np.array([gt.w_px, gt.h_px])
        keep = math.exp(-gap / cfg.drift_frames)
        self._drift = keep * self._drift + cfg.drift * math.sqrt(gap) * draws[0:2] * size
        box, err = self._noisy(gt, self._drift, draws)
        self._last_box = box
        return TrackerOutput(box, float(math.exp(-4.0 * err)))

    def _frame_draws(self, f: int) -> tuple[np.ndarray, float]:
        """Frame ``f``'s random numbers, from the seed and the frame alone (a tracked and a searched
        frame draw the same): six normals (drift, centre and size jitter) and the dropout's uniform."""
        rng = np.random.default_rng([self.config.seed, f])
        draws = rng.standard_normal(6)
        return draws, float(rng.random())

    def _noisy(self, gt: Box, drift: np.ndarray, draws: np.ndarray) -> tuple[Box, float]:
        """``gt`` with ``drift`` and this frame's centre and size jitter and the scale error; and the
        centre error in box diagonals."""
        cfg = self.config
        size = np.array([gt.w_px, gt.h_px])
        centre = np.array([gt.cx_px, gt.cy_px]) + drift + cfg.center_noise * draws[2:4] * size
        wh = size * cfg.scale_error * np.exp(cfg.size_noise * draws[4:6])
        err = float(np.hypot(*(centre - [gt.cx_px, gt.cy_px])) / max(float(np.hypot(*size)), 1e-9))
        return Box.from_center((centre[0], centre[1], wh[0], wh[1])), err

    def redetect(self, frame: np.ndarray, around: Box, widen: float) -> list[TrackerOutput]:
        """The frame's ground-truth box with the noise model, score 1.0 (the module docstring), or
        no candidate while the target is hidden or in a dropout; the track is not moved."""
        f = self._take_frame("track")
        if self._last_box is None:
            raise RuntimeError("gt-noise: redetect() before init()")
        cfg = self.config
        self._last_frame = max(self._last_frame, f)
        draws, u = self._frame_draws(f)
        if f < self._lost_until:
            return []
        if cfg.dropout_prob > 0 and u < cfg.dropout_prob:  # a searched frame can start a dropout too
            self._lost_until = f + cfg.dropout_frames
            return []
        gt = self._gt_fn(f)
        if gt is None or not gt.is_valid():
            return []
        return [TrackerOutput(self._noisy(gt, np.zeros(2), draws)[0], 1.0)]
