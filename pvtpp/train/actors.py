"""Losses ("actors"), kept apart from the generic training loop (pytracking's ``ltr`` style).

An actor turns a :class:`~pvtpp.train.sampling.Batch` into ``(loss, stats)``. All predictor losses
are L1, summed over the N × 4 outputs and divided by the batch size (as the official code does), on
the motion labels: the prediction is the network output times the relative motion factor (or the
raw output for the ``motion_factor: false`` ablation, which predicts raw motion).

* :class:`MotionActor`: P_M.
* :class:`VisualActor`: P_V, plus the auxiliary localisation loss: the motion each of the k search
  crops shows, estimated from its feature, L1 averaged over the k frames (official).
* :class:`JointActor`: P_MV with the joint weights (motion 0.1, visual 0.1, joint 1.0) and the
  auxiliary loss (official effective weight 0.3 · 0.3 = 0.09).
* Both visual actors add the tracker's own RPN loss (official 1.0 · cls + 1.2 · loc) when their
  feature source trains the tracker (:meth:`FeatureSource.tracker_loss`).
* :class:`KalmanActor`: the learnable KF (KF†): forecasts from the k + 1 input boxes by a
  differentiable filter, L1 on the boxes divided by the last input box's size.

Visual actors take a :class:`FeatureSource` that supplies template (B×C×7×7) and search
(B×k×C×31×31) features for a batch: a tracker's neck output, or random features in tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn

from pvtpp.train.sampling import Batch

__all__ = [
    "FeatureSource",
    "JointActor",
    "KalmanActor",
    "KalmanModule",
    "LossWeights",
    "MotionActor",
    "RandomFeatureSource",
    "VisualActor",
]


def _f(x: torch.Tensor) -> float:
    return float(x.detach().item())


def l1_sum_mean(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return (pred - target).abs().sum() / pred.shape[0]


@dataclass(frozen=True)
class LossWeights:
    motion: float = 0.1
    visual: float = 0.1
    joint: float = 1.0
    auxiliary: float = 0.09


class FeatureSource(Protocol):
    def features(self, batch: Batch, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """(template B×C×7×7, search B×k×C×31×31) for the batch's template and input frames."""

    def param_groups(self) -> list[dict[str, Any]]:
        """Trainable tracker parameters (neck, head) with their learning rates; [] if frozen."""

    def tracker_loss(self, batch: Batch) -> tuple[torch.Tensor, dict[str, float]] | None:
        """The tracker's own (weighted) loss from the latest ``features(batch)``; None if not trained."""

    def modules(self) -> list[nn.Module]:
        """The tracker modules that train (switched to train mode with the predictor); [] if frozen."""

    #: True: :meth:`features` gives the predictor's encoded features (``net.encode``'s outputs)
    encoded: bool


class RandomFeatureSource:
    """Features drawn from a seeded generator (tests; shapes of SiamRPN++'s last neck level)."""

    def __init__(
        self, channels: int = 256, seed: int = 0, template_size: int = 7, search_size: int = 31
    ) -> None:
        self.channels = channels
        self.template_size = template_size
        self.search_size = search_size
        self._gen = torch.Generator().manual_seed(seed)

    encoded = False

    def features(self, batch: Batch, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        b, k = batch.motion.shape[:2]
        c, t, s = self.channels, self.template_size, self.search_size
        template = torch.randn(b, c, t, t, generator=self._gen)
        search = torch.randn(b, k, c, s, s, generator=self._gen)
        return template.to(device), search.to(device)

    def param_groups(self) -> list[dict[str, Any]]:
        return []

    def tracker_loss(self, batch: Batch) -> None:
        return None

    def modules(self) -> list[nn.Module]:
        return []


def _tensors(batch: Batch, device: torch.device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return (
        torch.from_numpy(batch.motion).to(device),
        torch.from_numpy(batch.scale).to(device),
        torch.from_numpy(batch.target).to(device),
    )


class _NetActor:
    def __init__(
        self, net: nn.Module, motion_factor: bool = True, device: str | torch.device = "cpu"
    ) -> None:
        self.net = net
        self.motion_factor = motion_factor
        self.device = torch.device(device)

    def _scaled(self, raw: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        return raw * scale.unsqueeze(1) if self.motion_factor else raw

    def modules(self) -> list[nn.Module]:
        return [self.net]


class MotionActor(_NetActor):
    @classmethod
    def from_config(
        cls, net: nn.Module, features: Any, loss: Any, motion_factor: bool, device: str | torch.device
    ) -> MotionActor:
        """The actor a training config asks for (``loss``: its LossConfig; no features)."""
        return cls(net, motion_factor, device)

    def __call__(self, batch: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        motion, scale, target = _tensors(batch, self.device)
        loss = l1_sum_mean(self._scaled(self.net(motion), scale), target)
        return loss, {"loss": _f(loss)}


class VisualActor(_NetActor):
    #: the loss weights when none are given (P_V: its own decoder only, and the auxiliary loss)
    default_weights: LossWeights = LossWeights(motion=0.0, visual=1.0, joint=0.0)

    def __init__(
        self,
        net: nn.Module,
        features: FeatureSource,
        weights: LossWeights | None = None,
        motion_factor: bool = True,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(net, motion_factor, device)
        self.features = features
        self.weights = weights or self.default_weights

    @staticmethod
    def config_weights(loss: Any) -> LossWeights:
        """The weights a training config's LossConfig gives: P_V's own decoder only, with the
        configured auxiliary weight."""
        return LossWeights(motion=0.0, visual=1.0, joint=0.0, auxiliary=loss.auxiliary)

    @classmethod
    def from_config(
        cls,
        net: nn.Module,
        features: FeatureSource,
        loss: Any,
        motion_factor: bool,
        device: str | torch.device,
    ) -> VisualActor:
        """The actor a training config asks for (``loss``: its LossConfig)."""
        return cls(net, features, cls.config_weights(loss), motion_factor, device)

    def modules(self) -> list[nn.Module]:
        """The predictor and the tracker modules its feature source trains (the trainer switches
        them to train mode: official ``model.train()``, the backbone stays in eval mode)."""
        return [self.net, *self.features.modules()]

    def _aux(self, template: torch.Tensor, search: torch.Tensor, batch: Batch) -> torch.Tensor:
        """The auxiliary loss: from each of the k search features the branch estimates the motion
        its crop shows (``Batch.aux_target``); the L1 losses are averaged over the k frames (the
        official loss and the paper's L_V)."""
        label = torch.from_numpy(batch.aux_target).to(self.device)
        k = search.shape[1]
        aux = self.net.auxiliary_encoded if self.features.encoded else self.net.auxiliary
        return sum(l1_sum_mean(aux(template, search[:, j]), label[:, j]) for j in range(k)) / k

    def __call__(self, batch: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        _, scale, target = _tensors(batch, self.device)
        template, search = self.features.features(batch, self.device)
        forward = self.net.forward_encoded if self.features.encoded else self.net
        l_v = l1_sum_mean(self._scaled(forward(template, search), scale), target)
        l_aux = self._aux(template, search, batch)
        loss = self.weights.visual * l_v + self.weights.auxiliary * l_aux
        stats = {"l1_v": _f(l_v), "aux": _f(l_aux)}
        return self._with_tracker_loss(batch, loss, stats)

    def _with_tracker_loss(
        self, batch: Batch, loss: torch.Tensor, stats: dict[str, float]
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """Adds the tracker's RPN loss (joint training) when the feature source provides one."""
        tracker = self.features.tracker_loss(batch)
        if tracker is not None:
            loss = loss + tracker[0]
            stats.update(tracker[1])
        return loss, {"loss": _f(loss), **stats}


class JointActor(VisualActor):
    default_weights = LossWeights()

    @staticmethod
    def config_weights(loss: Any) -> LossWeights:
        """All four weights of the training config's LossConfig."""
        return LossWeights(loss.motion, loss.visual, loss.joint, loss.auxiliary)

    def __call__(self, batch: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        motion, scale, target = _tensors(batch, self.device)
        template, search = self.features.features(batch, self.device)
        forward = self.net.forward_all_encoded if self.features.encoded else self.net.forward_all
        out_m, out_v, out_mv = forward(motion, template, search)
        l_m = l1_sum_mean(self._scaled(out_m, scale), target)
        l_v = l1_sum_mean(self._scaled(out_v, scale), target)
        l_mv = l1_sum_mean(self._scaled(out_mv, scale), target)
        l_aux = self._aux(template, search, batch)
        w = self.weights
        loss = w.motion * l_m + w.visual * l_v + w.joint * l_mv + w.auxiliary * l_aux
        stats = {"l1_m": _f(l_m), "l1_v": _f(l_v), "l1_mv": _f(l_mv), "aux": _f(l_aux)}
        return self._with_tracker_loss(batch, loss, stats)


class KalmanModule(nn.Module):
    """A differentiable constant-velocity KF with learnable (log) noise diagonals.

    Initial values are the official ones (q = 1, r = 10, p0 = 100). The IoU gate is not applied in
    training (every measurement updates the filter).
    """

    def __init__(self) -> None:
        super().__init__()
        self.log_q = nn.Parameter(torch.zeros(8, dtype=torch.float64))
        self.log_r = nn.Parameter(torch.full((4,), math.log(10.0), dtype=torch.float64))
        self.log_p0 = nn.Parameter(torch.full((8,), math.log(100.0), dtype=torch.float64))

    def diagonals(self) -> dict[str, list[float]]:
        return {
            "q_diag": torch.exp(self.log_q).tolist(),
            "r_diag": torch.exp(self.log_r).tolist(),
            "p0_diag": torch.exp(self.log_p0).tolist(),
        }

    def forward(self, boxes: torch.Tensor, stride: torch.Tensor, num_targets: int) -> torch.Tensor:
        """boxes B×(k+1)×4 xywh at frame gap ``stride`` (B) -> forecasts B×N×4 at +1…+N."""
        boxes = boxes.double()
        b = boxes.shape[0]
        dev = boxes.device
        eye8 = torch.eye(8, dtype=torch.float64, device=dev)
        q = torch.diag(torch.exp(self.log_q))
        r = torch.diag(torch.exp(self.log_r))
        x = torch.cat([boxes[:, 0], torch.zeros(b, 4, dtype=torch.float64, device=dev)], dim=1).unsqueeze(2)
        p = torch.diag(torch.exp(self.log_p0)).expand(b, 8, 8)
        dt = stride.double().view(b, 1, 1)
        f = eye8.expand(b, 8, 8).clone()
        idx = torch.arange(4, device=dev)
        f[:, idx, idx + 4] = dt[:, :, 0]
        for i in range(1, boxes.shape[1]):
            x = f @ x
            p = f @ p @ f.transpose(1, 2) + q * dt * dt
            s = p[:, :4, :4] + r
            k = p[:, :, :4] @ torch.linalg.inv(s)
            x = x + k @ (boxes[:, i].unsqueeze(2) - x[:, :4])
            p = p - k @ p[:, :4]
        steps = torch.arange(1, num_targets + 1, dtype=torch.float64, device=dev).view(1, -1, 1)
        return x[:, None, :4, 0] + steps * x[:, None, 4:, 0]


class KalmanActor:
    def __init__(self, module: KalmanModule, device: str | torch.device = "cpu") -> None:
        self.net = module
        self.device = torch.device(device)

    def modules(self) -> list[nn.Module]:
        return [self.net]

    def __call__(self, batch: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        boxes = torch.from_numpy(batch.input_boxes.astype(np.float64)).to(self.device)
        target = torch.from_numpy(batch.target_boxes.astype(np.float64)).to(self.device)
        stride = torch.from_numpy(batch.stride.astype(np.float64)).to(self.device)
        pred = self.net(boxes, stride, target.shape[1])
        size = boxes[:, -1, 2:].repeat(1, 2).unsqueeze(1)
        loss = l1_sum_mean(pred / size, target / size)
        return loss, {"loss": _f(loss)}
