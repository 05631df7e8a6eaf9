"""The network behind :class:`pvtpp.trackers.siamrpn.SiamRPNTracker`: crops in, scores and box deltas out.

:class:`SiamRPNNetwork` is what the tracker asks of its network (torch here, :class:`TorchSiamRPNNet`;
ONNX Runtime in :mod:`pvtpp.trackers.onnx_runtime`); :class:`SearchRecord` is where the last search
looked and which anchor it chose (what SiamMask's mask branch reads). Both are re-exported by
:mod:`pvtpp.trackers.siamrpn`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from pvtpp.trackers.base import TrackerFeatures

__all__ = ["SearchRecord", "SiamRPNNetwork", "TorchSiamRPNNet"]


@dataclass(frozen=True)
class SearchRecord:
    """Where the last :meth:`SiamRPNTracker.track` searched and which anchor it chose (pysot's
    ``crop_box`` and ``best_idx``; what SiamMask's mask branch needs)."""

    #: the chosen anchor's index in the flattened (anchor, row, col) score map
    best_index: int
    #: the search centre in the frame (before this track's update)
    centre_x_px: float
    centre_y_px: float
    #: the search square's side in the frame (pysot's rounded ``s_x``)
    side_px: int
    #: the crop's side after resizing (the network's input)
    instance_size_px: int
    #: the score map's side
    score_size: int


class SiamRPNNetwork(ABC):
    """What the tracker asks of its network: a template crop, then search crops (1 x 3 x S x S
    float32, 0-255 BGR) to per-anchor foreground scores (N) and box deltas (4 x N, pysot's order)."""

    #: the network's configuration (anchors and ``cfg.TRACK`` are the tracker's)
    config: Any

    @abstractmethod
    def template(self, z_crop: np.ndarray) -> None:
        """Set the exemplar."""

    @abstractmethod
    def blend_template(self, z_crop: np.ndarray, rate: float) -> None:
        """Blend the exemplar with a new crop's: every level ``(1 - rate) * old + rate * new``."""

    @abstractmethod
    def search(self, x_crop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(scores, deltas) of a search crop against the exemplar."""

    @abstractmethod
    def features(self) -> TrackerFeatures:
        """The last level's template and search features (search None before the first search)."""


class TorchSiamRPNNet(SiamRPNNetwork):
    """A :class:`pvtpp.models.siamrpn.SiamRPN` run by torch (``num_threads`` intra-op threads while it runs)."""

    def __init__(self, model: Any, num_threads: int | None = None) -> None:
        import torch

        self.model = model.eval()
        self.config = model.config
        self.num_threads = num_threads
        #: where the network runs (:meth:`use_device`); crops go there, scores and deltas come back
        self.device = "cpu"
        self._torch = torch
        self._searched = False

    def _run(self, fn: Any, *args: Any) -> Any:
        torch = self._torch
        prev = torch.get_num_threads()
        if self.num_threads:
            torch.set_num_threads(self.num_threads)
        try:
            with torch.inference_mode():
                return fn(*args)
        finally:
            if self.num_threads:
                torch.set_num_threads(prev)

    def use_device(self, device: str) -> None:
        """Move the network to torch device ``device`` (``cpu``, ``cuda``)."""
        self.model.to(device)
        self.device = device

    def _tensor(self, crop: np.ndarray) -> Any:
        x = self._torch.from_numpy(crop)
        return x if self.device == "cpu" else x.to(self.device)

    def template(self, z_crop: np.ndarray) -> None:
        self._run(self.model.template, self._tensor(z_crop))
        self._searched = False

    def blend_template(self, z_crop: np.ndarray, rate: float) -> None:
        model = self.model
        if model.zf is None:
            raise RuntimeError("TorchSiamRPNNet.blend_template called before template")
        old = model.zf
        self._run(model.template, self._tensor(z_crop))
        model.zf = [(1.0 - rate) * a + rate * b for a, b in zip(old, model.zf)]

    def search(self, x_crop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        outputs = self._run(self.model.track, self._tensor(x_crop))
        self._searched = True
        cls, loc = outputs["cls"], outputs["loc"]
        score = cls.permute(1, 2, 3, 0).contiguous().view(2, -1).permute(1, 0)
        score = self._torch.softmax(score, dim=1)[:, 1].cpu().numpy()
        delta = loc.permute(1, 2, 3, 0).contiguous().view(4, -1).cpu().numpy().copy()
        return score, delta

    def features(self) -> TrackerFeatures:
        """The last level's features, torch tensors on :attr:`device` (a predictor moves them to its own)."""
        search = self.model.xf[-1] if self._searched else None
        return TrackerFeatures(template=self.model.zf[-1], search=search)
