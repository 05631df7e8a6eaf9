"""Visual features for P_V / P_MV training from a SiamRPN++-style tracker model.

:class:`TrackerFeatureSource` crops, for each sample, the template (``exemplar_size`` px, context
0.5, around the template frame's ground truth) and the k search regions (``instance_size`` px,
each centred on the *previous* sampled frame's ground truth, with the template's scale rule),
runs the tracker's frozen backbone and its neck (trainable at ``neck_lr``), and returns the last
neck level: template B×C×7×7 and search B×k×C×31×31, the tensors the predictors consume at run
time. Any module with ``backbone`` and ``neck`` attributes works (``pvtpp.models.siamrpn.SiamRPN``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from pvtpp.train.sampling import Batch

__all__ = ["TrackerFeatureSource"]


def _center_size(box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y, w, h = (float(v) for v in box)
    return np.array([x + (w - 1) / 2, y + (h - 1) / 2]), np.array([w, h])


class TrackerFeatureSource:
    def __init__(
        self,
        model: nn.Module,
        sequences: Sequence[Any],
        exemplar_size: int = 127,
        instance_size: int = 255,
        context_amount: float = 0.5,
        neck_lr: float = 1e-4,
        train_neck: bool = True,
    ) -> None:
        for attr in ("backbone", "neck"):
            if not hasattr(model, attr):
                raise TypeError(f"the feature model needs a '{attr}' attribute (a SiamRPN-style model)")
        for i, seq in enumerate(sequences):
            if not callable(getattr(seq, "frame", None)):
                raise ValueError(f"sequence {i} has no frames: visual training needs images")
        self.model = model
        self.sequences = list(sequences)
        self.exemplar_size = exemplar_size
        self.instance_size = instance_size
        self.context = context_amount
        self.neck_lr = neck_lr
        self.train_neck = train_neck
        for p in model.backbone.parameters():
            p.requires_grad_(False)
        for p in model.neck.parameters():
            p.requires_grad_(train_neck)

    def _s_z(self, size: np.ndarray) -> float:
        pad = self.context * float(size.sum())
        return math.sqrt((size[0] + pad) * (size[1] + pad))

    def _crop(self, frame: np.ndarray, center: np.ndarray, out: int, side: float) -> np.ndarray:
        from pvtpp.trackers.siamrpn import get_subwindow

        return get_subwindow(frame, center, out, round(side), np.mean(frame, axis=(0, 1)))

    def crops(self, batch: Batch) -> tuple[np.ndarray, np.ndarray]:
        """(template crops B×3×Z×Z, search crops B×k×3×X×X), float32 0-255 BGR."""
        zs, xs = [], []
        for s in batch.samples:
            seq = self.sequences[s.sequence]
            gt = seq.gt_xywh
            c, size = _center_size(gt[s.template_frame])
            zs.append(self._crop(seq.frame(s.template_frame), c, self.exemplar_size, self._s_z(size))[0])
            row = []
            for prev, cur in zip(s.input_frames[:-1], s.input_frames[1:]):
                c, size = _center_size(gt[prev])
                side = self._s_z(size) * self.instance_size / self.exemplar_size
                row.append(self._crop(seq.frame(cur), c, self.instance_size, side)[0])
            xs.append(np.stack(row))
        return np.stack(zs), np.stack(xs)

    def _last_level(self, x: torch.Tensor) -> torch.Tensor:
        self.model.backbone.eval()
        with torch.no_grad():
            feats = self.model.backbone(x)
        with torch.set_grad_enabled(self.train_neck and torch.is_grad_enabled()):
            out = self.model.neck(feats)
        return out[-1] if isinstance(out, (list, tuple)) else out

    def features(self, batch: Batch, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        z, x = self.crops(batch)
        b, k = x.shape[:2]
        zt = torch.from_numpy(z).to(device)
        xt = torch.from_numpy(x.reshape(b * k, *x.shape[2:])).to(device)
        template = self._last_level(zt)
        search = self._last_level(xt)
        return template, search.reshape(b, k, *search.shape[1:])

    def param_groups(self) -> list[dict[str, Any]]:
        if not self.train_neck:
            return []
        return [{"params": list(self.model.neck.parameters()), "lr": self.neck_lr}]
