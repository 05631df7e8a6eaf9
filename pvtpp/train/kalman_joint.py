"""KF‡: the learnable Kalman filter trained jointly with the tracker (``net.kind: kalman-joint``).

The paper's KF‡ (Haarnoja et al. 2016, "Backprop KF") is KF† trained end to end with the tracker
by back-propagation, on the same training as PVT++. Here a training sample's measurements are
what the tracker reports on its search crops: for each of the k search crops (centred on the
previous box, :class:`~pvtpp.train.features.TrackerFeatureSource`), the RPN head's outputs are
turned into a box by the tracker's own rule (:func:`tracker_boxes`: the cosine-windowed,
scale/ratio-penalised best anchor, its regressed box, the size smoothed by ``penalty · score ·
lr``), differentiable in the regression and the score. The filter
(:class:`~pvtpp.train.actors.KalmanModule`, noise diagonals learned) runs on the first input box
and these k measurements and forecasts +1…+N; the loss is KF†'s (L1 on the boxes divided by the
last input box's size), plus the tracker's RPN loss when the feature source trains the tracker
(``optim.neck_lr`` / ``head_lr`` with ``loss.rpn_cls`` / ``rpn_loc``), so that the neck and head
learn from the filter's forecast error too. The checkpoint is a learnable-KF one (its diagonals,
read by ``kf-joint``) with the trained tracker parts when they train.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from pvtpp.train.actors import KalmanModule, l1_sum_mean
from pvtpp.train.sampling import Batch

__all__ = ["JointKalmanActor", "tracker_boxes"]


def _change(r: torch.Tensor) -> torch.Tensor:
    return torch.maximum(r, 1.0 / r)


def _sz(w: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    pad = (w + h) * 0.5
    return torch.sqrt((w + pad) * (h + pad))


def tracker_boxes(
    cls: torch.Tensor,
    loc: torch.Tensor,
    centre_boxes: np.ndarray,
    window: np.ndarray,
    anchors: np.ndarray,
    track: Any,
) -> torch.Tensor:
    """M×4 xywh (image px, before the image clip): the boxes ``SiamRPNTracker.track`` reports for
    M search crops from their RPN outputs ``cls`` (M×2A×S×S) and ``loc`` (M×4A×S×S), each crop
    centred on ``centre_boxes[m]`` (xywh, the previous box) at the template's scale. ``track`` is
    the tracker's ``TrackConfig``; ``window`` and ``anchors`` its score-map geometry."""
    m = cls.shape[0]
    dt = loc.dtype
    score = cls.reshape(m, 2, -1)
    score = torch.softmax(score, dim=1)[:, 1]  # M × (A·S·S), the tracker's anchor order
    delta = loc.view(m, 4, -1)
    a = torch.as_tensor(anchors, dtype=dt, device=loc.device)
    pred = torch.stack(
        [
            delta[:, 0] * a[:, 2] + a[:, 0],
            delta[:, 1] * a[:, 3] + a[:, 1],
            torch.exp(delta[:, 2]) * a[:, 2],
            torch.exp(delta[:, 3]) * a[:, 3],
        ],
        dim=1,
    )  # M × 4 × (A·S·S), crop pixels around its centre
    cb = torch.as_tensor(np.asarray(centre_boxes, dtype=np.float64), device=loc.device)
    size = cb[:, 2:].to(dt)
    centre = (cb[:, :2] + (cb[:, 2:] - 1) / 2).to(dt)
    context = track.context_amount * size.sum(dim=1)
    s_z = torch.sqrt((size[:, 0] + context) * (size[:, 1] + context))
    scale_z = (track.exemplar_size / s_z).unsqueeze(1)
    s_c = _change(_sz(pred[:, 2], pred[:, 3]) / _sz(size[:, :1] * scale_z, size[:, 1:] * scale_z))
    r_c = _change((size[:, :1] / size[:, 1:]) / (pred[:, 2] / pred[:, 3]))
    penalty = torch.exp(-(r_c * s_c - 1) * track.penalty_k)
    win = torch.as_tensor(window, dtype=dt, device=loc.device)
    with torch.no_grad():
        pscore = (penalty * score) * (1 - track.window_influence) + win * track.window_influence
        best = torch.argmax(pscore, dim=1)
    rows = torch.arange(m, device=loc.device)
    bbox = pred[rows, :, best] / scale_z
    lr = (penalty[rows, best] * score[rows, best] * track.lr).unsqueeze(1)
    cxy = bbox[:, :2] + centre
    wh = size * (1 - lr) + bbox[:, 2:] * lr
    return torch.cat([cxy - wh / 2, wh], dim=1)


class JointKalmanActor:
    """KF‡'s loss for a batch (see the module docstring)."""

    def __init__(
        self, module: KalmanModule, features: Any, tracker: Any, device: str | torch.device = "cpu"
    ) -> None:
        if not hasattr(features.model, "rpn_head"):
            raise TypeError("KF‡ needs the tracker's 'rpn_head' (a SiamRPN model)")
        self.net = module
        self.features = features
        self.tracker = tracker
        self.device = torch.device(device)

    @classmethod
    def from_config(
        cls, module: KalmanModule, features: Any, tracker: Any, device: str | torch.device
    ) -> JointKalmanActor:
        return cls(module, features, tracker, device)

    def modules(self) -> list[torch.nn.Module]:
        return [self.net, *self.features.modules()]

    def measurements(self, batch: Batch) -> torch.Tensor:
        """B×k×4: the tracker's boxes on the k search crops of each sample (float64)."""
        zf, xf = self.features.levels(batch, self.device)
        b = len(batch.samples)
        k = xf[-1].shape[0] // b
        head = self.features.model.rpn_head
        cls, loc = head([f.repeat_interleave(k, dim=0) for f in zf], xf)
        centres = np.stack([s.crop_boxes[:-1] for s in batch.samples]).reshape(b * k, 4)
        t = self.tracker
        boxes = tracker_boxes(cls.double(), loc.double(), centres, t.window, t.anchors, t.config.track)
        return boxes.view(b, k, 4)

    def __call__(self, batch: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        return self.loss(batch, self.measurements(batch))

    def loss(self, batch: Batch, measurements: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
        """The loss from the batch's tracker ``measurements`` (B×k×4, :meth:`measurements`)."""
        first = torch.from_numpy(batch.input_boxes[:, :1].astype(np.float64)).to(self.device)
        boxes = torch.cat([first, measurements], dim=1)
        target = torch.from_numpy(batch.target_boxes.astype(np.float64)).to(self.device)
        stride = torch.from_numpy(batch.stride.astype(np.float64)).to(self.device)
        pred = self.net(boxes, stride, target.shape[1])
        size = torch.from_numpy(batch.input_boxes[:, -1, 2:].astype(np.float64)).repeat(1, 2).unsqueeze(1)
        loss = l1_sum_mean(pred / size, target / size)
        stats = {"l1_kf": float(loss.detach())}
        tracker = self.features.tracker_loss(batch)
        if tracker is not None:
            loss = loss + tracker[0].double()
            stats.update(tracker[1])
        return loss, {"loss": float(loss.detach()), **stats}
