"""Dynamic temporal sampling (the official latency-aware dataset's rule).

For a trajectory of ground-truth boxes, one training sample takes ``k + 1`` input frames at a
stride ``L = latency + 1 + U{-jitter…jitter}`` (official: 3 + 1 ± 1, so 3, 4 or 5 frames), giving
k motions, and targets at ``+1 … +N`` frames after the last input frame. The motion labels are the
raw normalised motions from the last input box to each target box; the relative motion factor is
``mean_k |m| / L``. For visual predictors each input frame's search crop is centred on the previous
sampled frame's input box (the ground truth, or with ``input_noise`` the noised box, as a tracker's
previous output centres its search region at run time), and the template frame lies within
``template_range_frames`` of the first input frame (:class:`Sample` carries those frame indices).
The auxiliary label of input frame j (``aux_target``) is the motion its search crop shows: from the
previous input box (the crop's centre) to frame j's ground truth; without noise it is the input
motion itself (the official label). With ``noise_crops = False`` the noise stays on the motion
inputs and the crops are centred on the ground truth (their auxiliary label is then the clean
motion): the crops are then a function of (frame, stride) alone, which a feature cache can hold
(:mod:`pvtpp.train.feature_cache`).

Trajectories come in groups (:class:`TrajectoryGroup`, :meth:`TemporalSampler.mixed`): each sample
first picks a group by its weight (its share of the samples), then a trajectory of it. A group can
carry its own latency schedule (``strides_frames``: the strides a flight's results were made at; a
sample draws one of them instead of ``latency + 1 ± jitter``) and its own input noise
(``residuals``: blocks of consecutive tracker errors of a flight, rows ``[Δcx / w, Δcy / h,
log(w / w_gt), log(h / h_gt)]``; a noised sample takes ``k + 1`` consecutive rows of one block instead
of Gaussian noise, so the errors keep the tracker's correlation from frame to frame). One group
without either samples exactly as a plain list of trajectories does.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pvtpp.fieldchecks import at_least, require_in_range, require_positive
from pvtpp.predictors.motion_factor import box_motion, motion_input

__all__ = ["Batch", "Sample", "SamplingConfig", "TemporalSampler", "TrajectoryGroup", "xywh_to_center"]


@dataclass(frozen=True)
class SamplingConfig:
    num_input: int = 3  # k motions (k + 1 input frames)
    num_targets: int = 3  # N future offsets
    latency_frames: int = 3  # L = latency + 1 ± jitter
    jitter_frames: int = 1
    template_range_frames: int = 100
    samples_per_epoch: int = 10000
    input_noise: float = 0.0  # tracker-like noise on input boxes: centre std (x size), log-size std
    input_noise_prob: float = 1.0  # fraction of the samples that get the input noise
    noise_crops: bool = True  # the noised input boxes centre the search crops (False: the ground truth)

    def __post_init__(self) -> None:
        at_least("SamplingConfig: num_input", self.num_input, 1)
        at_least("SamplingConfig: num_targets", self.num_targets, 1)
        if self.latency_frames + 1 - self.jitter_frames < 1:
            raise ValueError("SamplingConfig: latency_frames + 1 - jitter_frames must be >= 1")
        require_in_range(self, "input_noise_prob", 0, 1)
        at_least("SamplingConfig: samples_per_epoch", self.samples_per_epoch, 1)

    @property
    def max_stride(self) -> int:
        return self.latency_frames + 1 + self.jitter_frames

    def span_frames(self, stride: int) -> int:
        return self.num_input * stride + self.num_targets + 1


def xywh_to_center(b: np.ndarray) -> np.ndarray:
    b = np.asarray(b, dtype=np.float64)
    return np.concatenate([b[..., :2] + b[..., 2:] / 2, b[..., 2:]], axis=-1)


@dataclass(frozen=True)
class TrajectoryGroup:
    """Trajectories (``T × 4`` xywh arrays) sampled together: ``weight`` is the group's share of the
    samples (normalised over the groups); ``strides_frames`` the latency schedule (empty: the
    config's ``latency + 1 ± jitter``); ``residuals`` the tracker-error blocks (``B × 4`` each; empty:
    the config's Gaussian ``input_noise``)."""

    trajectories: Sequence[np.ndarray]
    weight: float = 1.0
    strides_frames: tuple[int, ...] = ()
    residuals: tuple[np.ndarray, ...] = field(default=())

    def __post_init__(self) -> None:
        require_positive(self, "weight")
        if any(int(s) < 1 for s in self.strides_frames):
            raise ValueError(f"TrajectoryGroup: strides must be >= 1 frame, got {self.strides_frames}")
        for r in self.residuals:
            if r.ndim != 2 or r.shape[1] != 4 or not np.all(np.isfinite(r)):
                raise ValueError(f"TrajectoryGroup: residual blocks must be finite B × 4, got {r.shape}")


@dataclass(frozen=True)
class Sample:
    sequence: int
    stride: int
    input_frames: tuple[int, ...]  # k + 1 frame indices
    target_frames: tuple[int, ...]  # N frame indices
    template_frame: int
    motion: np.ndarray  # k × 8 network input
    scale: np.ndarray  # 4, relative motion factor
    target: np.ndarray  # N × 4 motion labels
    input_boxes: np.ndarray  # (k + 1) × 4 xywh (possibly noised)
    target_boxes: np.ndarray  # N × 4 xywh
    aux_target: np.ndarray  # k × 4: crop box j-1 (the search crop's centre) -> ground truth j
    crop_boxes: np.ndarray  # (k + 1) × 4 xywh: box j-1 centres and sizes the search crop of frame j


@dataclass(frozen=True)
class Batch:
    """Stacked samples as float32 arrays (converted to tensors by the actors)."""

    motion: np.ndarray  # B × k × 8
    scale: np.ndarray  # B × 4
    target: np.ndarray  # B × N × 4
    stride: np.ndarray  # B
    input_boxes: np.ndarray  # B × (k+1) × 4
    target_boxes: np.ndarray  # B × N × 4
    aux_target: np.ndarray  # B × k × 4
    samples: tuple[Sample, ...]


class TemporalSampler:
    """Draws :class:`Sample` s from trajectories (``T × 4`` xywh arrays) with a given generator."""

    def __init__(self, trajectories: Sequence[np.ndarray], cfg: SamplingConfig) -> None:
        self._setup([TrajectoryGroup(trajectories)], cfg)

    @classmethod
    def mixed(cls, groups: Sequence[TrajectoryGroup], cfg: SamplingConfig) -> TemporalSampler:
        """A sampler over several groups (:class:`TrajectoryGroup`); sequence indices run over the
        groups' trajectories in order."""
        sampler = cls.__new__(cls)
        sampler._setup(list(groups), cfg)
        return sampler

    def _setup(self, groups: list[TrajectoryGroup], cfg: SamplingConfig) -> None:
        if not groups:
            raise ValueError("TemporalSampler: no trajectory group")
        self.cfg = cfg
        self.groups = groups
        self.trajectories = [np.asarray(t, dtype=np.float64) for g in groups for t in g.trajectories]
        for i, t in enumerate(self.trajectories):
            if t.ndim != 2 or t.shape[1] != 4:
                raise ValueError(f"trajectory {i}: expected T × 4 boxes, got shape {t.shape}")
            if not np.all(np.isfinite(t)) or np.any(t[:, 2:] <= 0):
                raise ValueError(f"trajectory {i}: boxes must be finite with positive size")
        # per group: the usable trajectories (long enough for its largest stride), its residual
        # blocks long enough for k + 1 input frames
        self._usable: list[list[int]] = []
        self._blocks: list[list[np.ndarray]] = []
        first = 0
        for n, g in enumerate(groups):
            longest = max(g.strides_frames) if g.strides_frames else cfg.max_stride
            need = cfg.span_frames(longest)
            idx = range(first, first + len(g.trajectories))
            usable = [i for i in idx if len(self.trajectories[i]) >= need]
            if not usable:
                raise ValueError(
                    f"group {n}: no trajectory is long enough: need {need} frames "
                    f"(k={cfg.num_input}, N={cfg.num_targets}, max stride {longest})"
                )
            self._usable.append(usable)
            blocks = [np.asarray(r, np.float64) for r in g.residuals if len(r) >= cfg.num_input + 1]
            if g.residuals and not blocks:
                raise ValueError(f"group {n}: no residual block has {cfg.num_input + 1} rows")
            self._blocks.append(blocks)
            first += len(g.trajectories)
        self.usable = [i for u in self._usable for i in u]
        w = np.array([g.weight for g in groups], dtype=np.float64)
        self._weights = w / w.sum()

    def _stride(self, group: int, rng: np.random.Generator) -> int:
        strides = self.groups[group].strides_frames
        if strides:
            return int(strides[int(rng.integers(len(strides)))])
        cfg = self.cfg
        return cfg.latency_frames + 1 + int(rng.integers(-cfg.jitter_frames, cfg.jitter_frames + 1))

    def _noise(self, group: int, rng: np.random.Generator, n: int) -> np.ndarray:
        blocks = self._blocks[group]
        if not blocks:
            return rng.normal(0.0, self.cfg.input_noise, (n, 4))
        block = blocks[int(rng.integers(len(blocks)))]
        j = int(rng.integers(0, len(block) - n + 1))
        return block[j : j + n]

    def sample(self, rng: np.random.Generator) -> Sample:
        cfg = self.cfg
        group = 0 if len(self.groups) == 1 else int(rng.choice(len(self.groups), p=self._weights))
        usable = self._usable[group]
        seq = usable[int(rng.integers(len(usable)))]
        traj = self.trajectories[seq]
        stride = self._stride(group, rng)
        span = cfg.span_frames(stride)
        start = int(rng.integers(0, len(traj) - span + 1))
        inputs = tuple(start + i * stride for i in range(cfg.num_input + 1))
        last = inputs[-1]
        targets = tuple(last + n for n in range(1, cfg.num_targets + 1))
        lo = max(0, start - cfg.template_range_frames)
        hi = min(len(traj) - 1, start + cfg.template_range_frames)
        template = int(rng.integers(lo, hi + 1))
        boxes = traj[list(inputs)].copy()
        truth = xywh_to_center(boxes)
        centers = truth
        has_noise = cfg.input_noise > 0 or bool(self._blocks[group])
        noised = has_noise and rng.random() < cfg.input_noise_prob
        if noised:
            # tracker-like errors on the input boxes (they are tracker outputs at run time)
            noise = self._noise(group, rng, len(boxes))
            centers = truth.copy()
            centers[:, :2] += noise[:, :2] * centers[:, 2:]
            centers[:, 2:] *= np.exp(noise[:, 2:])
            boxes = np.concatenate([centers[:, :2] - centers[:, 2:] / 2, centers[:, 2:]], axis=1)
        motions = box_motion(centers[:-1], centers[1:])
        crop_boxes = boxes
        aux = motions
        if noised and cfg.noise_crops:
            aux = box_motion(centers[:-1], truth[1:])
        elif noised:
            crop_boxes = traj[list(inputs)].copy()
            aux = box_motion(truth[:-1], truth[1:])
        gaps = np.full(cfg.num_input, float(stride))
        tboxes = traj[list(targets)]
        target = box_motion(centers[-1][None, :], xywh_to_center(tboxes))
        return Sample(
            seq,
            stride,
            inputs,
            targets,
            template,
            motion_input(motions, gaps),
            np.abs(motions).mean(axis=0) / stride,
            target,
            boxes,
            tboxes,
            aux,
            crop_boxes,
        )

    def batch(self, rng: np.random.Generator, size: int) -> Batch:
        samples = tuple(self.sample(rng) for _ in range(size))
        f32 = np.float32
        return Batch(
            np.stack([s.motion for s in samples]).astype(f32),
            np.stack([s.scale for s in samples]).astype(f32),
            np.stack([s.target for s in samples]).astype(f32),
            np.array([s.stride for s in samples], dtype=f32),
            np.stack([s.input_boxes for s in samples]).astype(f32),
            np.stack([s.target_boxes for s in samples]).astype(f32),
            np.stack([s.aux_target for s in samples]).astype(f32),
            samples,
        )
