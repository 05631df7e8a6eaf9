"""Visual features for P_V / P_MV training from a SiamRPN++-style tracker model.

:class:`TrackerFeatureSource` crops, for each sample, the template (``exemplar_size`` px, context
0.5, around the template frame's ground truth) and the k search regions (``instance_size`` px,
each centred on the *previous* sampled frame's input box, with the template's scale rule: the
ground truth, as the official code does, or the noised box with ``input_noise``),
runs the tracker's frozen backbone and its neck (trainable at ``neck_lr``), and returns the last
neck level: template B×C×7×7 and search B×k×C×31×31, the tensors the predictors consume at run
time. Any module with ``backbone`` and ``neck`` attributes works (``pvtpp.models.siamrpn.SiamRPN``).

With ``rpn_weights = (cls, loc)`` (official joint training: 1.0, 1.2) the same forward also gives
the tracker's own RPN loss (:meth:`TrackerFeatureSource.tracker_loss`): the RPN head (trainable at
``head_lr``) runs on all neck levels of each of the k search crops against the template, the
anchors are labelled by IoU with the current frame's ground truth in crop coordinates (pysot's
``AnchorTarget``: positive > 0.6, negative < 0.3, at most 16 positives of 64 samples, via
:class:`pvtpp.trackers.training.SiamRPNActor`), and the loss is cross-entropy on the labelled
anchors plus the weighted L1 on the positives' box deltas, averaged over the k frames. The
anchor sampling draws from a generator seeded by the sample's frame indices, so a batch's loss
is reproducible (and a resumed run matches). As in the official joint training (``model.train()``
with the backbone's BatchNorm frozen), the trained neck and head run in train mode while the
predictor trains (:meth:`TrackerFeatureSource.modules`: batch statistics, running statistics
updated); the backbone stays in eval mode.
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
        head_lr: float = 1e-5,
        rpn_weights: tuple[float, float] | None = None,
        seed: int = 0,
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
        self.head_lr = head_lr
        self.seed = seed
        self._anchors: Any = None
        self._last: tuple[Batch, torch.Tensor, dict[str, float]] | None = None
        if rpn_weights is not None:
            for attr in ("rpn_head", "config"):
                if not hasattr(model, attr):
                    raise TypeError(f"the tracker's RPN loss needs a '{attr}' attribute (a SiamRPN model)")
            from pvtpp.trackers.training import SiamRPNActor, TrackerTrainConfig

            cls_w, loc_w = (float(v) for v in rpn_weights)
            self._anchors = SiamRPNActor(model, TrackerTrainConfig(cls_weight=cls_w, loc_weight=loc_w))
        for p in model.backbone.parameters():
            p.requires_grad_(False)
        for p in model.neck.parameters():
            p.requires_grad_(train_neck)
        if hasattr(model, "rpn_head"):
            for p in model.rpn_head.parameters():
                p.requires_grad_(self._anchors is not None)

    @property
    def rpn_loss_enabled(self) -> bool:
        return self._anchors is not None

    def _s_z(self, size: np.ndarray) -> float:
        pad = self.context * float(size.sum())
        return math.sqrt((size[0] + pad) * (size[1] + pad))

    def _crop(self, frame: np.ndarray, center: np.ndarray, out: int, side: float) -> np.ndarray:
        from pvtpp.trackers.siamrpn import get_subwindow

        return get_subwindow(frame, center, out, round(side), np.mean(frame, axis=(0, 1)))

    def template_crop(self, sequence: int, frame: int) -> np.ndarray:
        """1×3×Z×Z: the template crop of ``frame`` around its ground truth (context 0.5)."""
        seq = self.sequences[sequence]
        c, size = _center_size(seq.gt_xywh[frame])
        return self._crop(seq.frame(frame), c, self.exemplar_size, self._s_z(size))

    def search_crop(self, sequence: int, frame: int, centre_box: np.ndarray) -> np.ndarray:
        """1×3×X×X: the search crop of ``frame`` centred on ``centre_box`` (xywh) with the
        template's scale rule (the tracker's search region around its previous box)."""
        c, size = _center_size(centre_box)
        side = self._s_z(size) * self.instance_size / self.exemplar_size
        return self._crop(self.sequences[sequence].frame(frame), c, self.instance_size, side)

    def crops(self, batch: Batch) -> tuple[np.ndarray, np.ndarray]:
        """(template crops B×3×Z×Z, search crops B×k×3×X×X), float32 0-255 BGR."""
        zs, xs = [], []
        for s in batch.samples:
            zs.append(self.template_crop(s.sequence, s.template_frame)[0])
            pairs = zip(s.crop_boxes[:-1], s.input_frames[1:])
            xs.append(np.stack([self.search_crop(s.sequence, cur, prev)[0] for prev, cur in pairs]))
        return np.stack(zs), np.stack(xs)

    def search_boxes(self, batch: Batch) -> np.ndarray:
        """B×k×4 (cx, cy, w, h): each input frame's ground truth in its search crop's pixels (the
        crop is centred on the previous input box, :meth:`crops`)."""
        out = np.zeros((len(batch.samples), len(batch.samples[0].input_frames) - 1, 4))
        centre = self.instance_size // 2
        for i, s in enumerate(batch.samples):
            gt = self.sequences[s.sequence].gt_xywh
            for j, (prev_box, cur) in enumerate(zip(s.crop_boxes[:-1], s.input_frames[1:])):
                c_prev, size_prev = _center_size(prev_box)
                c_cur, size_cur = _center_size(gt[cur])
                side = round(self._s_z(size_prev) * self.instance_size / self.exemplar_size)
                k = side / self.instance_size  # image px per crop px
                out[i, j, :2] = centre + (c_cur - c_prev) / k
                out[i, j, 2:] = size_cur / k
        return out

    #: :meth:`features` returns the predictor's encoded features (``EncodedFeatureSource``)
    encoded = False

    def cached_template(self, levels: list[torch.Tensor]) -> list[torch.Tensor]:
        """What a feature cache stores of a template crop's backbone levels (here: all of them)."""
        return levels

    def cached_search(self, levels: list[torch.Tensor]) -> list[torch.Tensor]:
        """What a feature cache stores of a search crop's backbone levels (here: all of them)."""
        return levels

    def backbone(self, x: torch.Tensor) -> list[torch.Tensor]:
        """The frozen backbone's output levels (eval mode, no gradient)."""
        self.model.backbone.eval()
        with torch.no_grad():
            feats = self.model.backbone(x)
        return list(feats) if isinstance(feats, (list, tuple)) else [feats]

    def backbone_features(
        self, batch: Batch, device: torch.device
    ) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """The backbone levels of the batch's template crops (B×…) and search crops (B·k×…)."""
        z, x = self.crops(batch)
        b, k = x.shape[:2]
        zt = torch.from_numpy(z).to(device)
        xt = torch.from_numpy(x.reshape(b * k, *x.shape[2:])).to(device)
        return self.backbone(zt), self.backbone(xt)

    def _neck(self, feats: list[torch.Tensor]) -> list[torch.Tensor]:
        with torch.set_grad_enabled(self.train_neck and torch.is_grad_enabled()):
            out = self.model.neck(feats if len(feats) > 1 else feats[0])
        return list(out) if isinstance(out, (list, tuple)) else [out]

    def levels(self, batch: Batch, device: torch.device) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """All neck levels of the template (B×…) and search crops (B·k×…); records the RPN loss of
        the batch when it is enabled (:meth:`tracker_loss`)."""
        zb, xb = self.backbone_features(batch, device)
        zf, xf = self._neck(zb), self._neck(xb)
        self._last = None
        if self._anchors is not None:
            self._last = (batch, *self._rpn_loss(batch, zf, xf, device))
        return zf, xf

    def features(self, batch: Batch, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        zf, xf = self.levels(batch, device)
        b = len(batch.samples)
        return zf[-1], xf[-1].reshape(b, xf[-1].shape[0] // b, *xf[-1].shape[1:])

    def _rpn_loss(
        self, batch: Batch, zf: list[torch.Tensor], xf: list[torch.Tensor], device: torch.device
    ) -> tuple[torch.Tensor, dict[str, float]]:
        boxes = self.search_boxes(batch)
        k = boxes.shape[1]
        labels, deltas, weights = [], [], []
        for i, s in enumerate(batch.samples):
            rng = np.random.default_rng([self.seed, s.sequence, s.template_frame, *s.input_frames])
            for j in range(k):
                cls, delta, weight = self._anchors.targets(boxes[i, j], rng)
                labels.append(cls)
                deltas.append(delta)
                weights.append(weight)
        cls_out, loc_out = self.model.rpn_head([f.repeat_interleave(k, dim=0) for f in zf], xf)
        loss, parts = self._anchors.loss_from_outputs(
            cls_out,
            loc_out,
            torch.from_numpy(np.stack(labels)).to(device),
            torch.from_numpy(np.stack(deltas)).to(device),
            torch.from_numpy(np.stack(weights)).to(device),
        )
        return loss, {"rpn": parts["total"], "rpn_cls": parts["cls"], "rpn_loc": parts["loc"]}

    def tracker_loss(self, batch: Batch) -> tuple[torch.Tensor, dict[str, float]] | None:
        """The RPN loss of the latest :meth:`features` call for ``batch`` (None when disabled)."""
        if self._anchors is None:
            return None
        if self._last is None or self._last[0] is not batch:
            raise RuntimeError("tracker_loss(batch) must follow features(batch) for the same batch")
        return self._last[1], self._last[2]

    def modules(self) -> list[nn.Module]:
        """The tracker modules that train: the neck (``train_neck``) and the RPN head (RPN losses)."""
        out = [self.model.neck] if self.train_neck else []
        if self._anchors is not None:
            out.append(self.model.rpn_head)
        return out

    def param_groups(self) -> list[dict[str, Any]]:
        groups = []
        if self.train_neck:
            groups.append({"params": list(self.model.neck.parameters()), "lr": self.neck_lr})
        if self._anchors is not None:
            groups.append({"params": list(self.model.rpn_head.parameters()), "lr": self.head_lr})
        return groups
