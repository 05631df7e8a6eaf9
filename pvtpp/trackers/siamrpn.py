"""SiamRPN++ tracker with pysot's tracking procedure (``SiamRPNTracker``) and predictor features.

``init`` crops the exemplar (context 0.5, resized to 127), ``track`` crops the instance (255) at
the last position, scores the 25 x 25 x 5 anchors, applies pysot's scale / aspect penalty
(``penalty_k``), cosine window (``window_influence``) and size learning rate (``lr``) and clips the
box to the image. The last neck level of the template (1 x 256 x 7 x 7) and of the search
region just tracked (1 x 256 x 31 x 31) come from that same forward pass (:meth:`features`).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from pvtpp.trackers.base import Tracker, TrackerFeatures, check_bgr_frame
from pvtpp.types import Box, TrackerOutput

__all__ = ["SiamRPNTracker", "get_subwindow"]

log = logging.getLogger(__name__)

#: file the trained default tracker loads when no checkpoint is given
DEFAULT_TINY_WEIGHTS = Path(__file__).resolve().parent / "weights" / "siamrpn_tiny.pt"


def get_subwindow(
    im: np.ndarray, pos: np.ndarray, model_sz: int, original_sz: float, avg_chans: np.ndarray
) -> np.ndarray:
    """pysot's crop: a square of side ``original_sz`` centred at ``pos`` (padded with the image
    mean), resized to ``model_sz``; returned as a 1 x 3 x S x S float32 array of 0-255 values."""
    import cv2

    sz = original_sz
    im_h, im_w, k = im.shape
    c = (original_sz + 1) / 2
    context_xmin = np.floor(pos[0] - c + 0.5)
    context_xmax = context_xmin + sz - 1
    context_ymin = np.floor(pos[1] - c + 0.5)
    context_ymax = context_ymin + sz - 1
    left_pad = int(max(0.0, -context_xmin))
    top_pad = int(max(0.0, -context_ymin))
    right_pad = int(max(0.0, context_xmax - im_w + 1))
    bottom_pad = int(max(0.0, context_ymax - im_h + 1))
    context_xmin += left_pad
    context_xmax += left_pad
    context_ymin += top_pad
    context_ymax += top_pad
    if any([top_pad, bottom_pad, left_pad, right_pad]):
        te_im = np.zeros((im_h + top_pad + bottom_pad, im_w + left_pad + right_pad, k), np.uint8)
        te_im[top_pad : top_pad + im_h, left_pad : left_pad + im_w, :] = im
        if top_pad:
            te_im[0:top_pad, left_pad : left_pad + im_w, :] = avg_chans
        if bottom_pad:
            te_im[im_h + top_pad :, left_pad : left_pad + im_w, :] = avg_chans
        if left_pad:
            te_im[:, 0:left_pad, :] = avg_chans
        if right_pad:
            te_im[:, im_w + left_pad :, :] = avg_chans
        im_patch = te_im[
            int(context_ymin) : int(context_ymax + 1), int(context_xmin) : int(context_xmax + 1), :
        ]
    else:
        im_patch = im[int(context_ymin) : int(context_ymax + 1), int(context_xmin) : int(context_xmax + 1), :]
    if not np.array_equal(model_sz, original_sz):
        im_patch = cv2.resize(im_patch, (model_sz, model_sz))
    return im_patch.transpose(2, 0, 1)[np.newaxis].astype(np.float32)


def _check_frame(frame: np.ndarray, where: str) -> None:
    check_bgr_frame(frame, where)
    if frame.shape[0] < 2 or frame.shape[1] < 2:
        raise ValueError(f"{where}: frame of shape {frame.shape} is too small")


class SiamRPNTracker(Tracker):
    """pysot's SiamRPN tracker around a :class:`pvtpp.models.siamrpn.SiamRPN` network.

    Build it with :meth:`from_preset` (``siamrpn_mobilev2_l234_dwxcorr``, ``siamrpn_r50_l234_dwxcorr``,
    ``siamrpn_tiny``) and an optional checkpoint, or :meth:`from_checkpoint` for a project
    checkpoint that carries its own config.
    """

    name: ClassVar[str] = "siamrpn"
    provides_features: ClassVar[bool] = True
    accepts_search_centre: ClassVar[bool] = True

    def __init__(self, model: Any, num_threads: int | None = None) -> None:
        import torch

        from pvtpp.models.siamrpn import tracking_anchors

        self.model = model.eval()
        self.config = model.config
        t = self.config.track
        a = self.config.anchor
        self.score_size = (t.instance_size - t.exemplar_size) // a.stride + 1 + t.base_size
        self.anchor_num = len(a.ratios) * len(a.scales)
        hanning = np.hanning(self.score_size)
        self.window = np.tile(np.outer(hanning, hanning).flatten(), self.anchor_num)
        self.anchors = tracking_anchors(a, self.score_size)
        self.num_threads = num_threads
        self._torch = torch
        self.center_pos: np.ndarray | None = None
        self.size: np.ndarray | None = None
        self.channel_average: np.ndarray | None = None
        self._features: TrackerFeatures | None = None

    # ----- construction ---------------------------------------------------------------------------
    @classmethod
    def from_preset(cls, preset: str, checkpoint: str | Path | None = None, **kw: Any) -> SiamRPNTracker:
        from pvtpp.models.siamrpn import PRESETS, SiamRPN, load_checkpoint_file, load_state_dict_strict

        if preset not in PRESETS:
            raise ValueError(f"unknown SiamRPN preset {preset!r} (known: {', '.join(sorted(PRESETS))})")
        model = SiamRPN(PRESETS[preset])
        if checkpoint is None:
            log.warning("%s: no checkpoint given, the network is randomly initialised", preset)
        else:
            load_state_dict_strict(model, load_checkpoint_file(checkpoint), where=str(checkpoint))
        return cls(model, **kw)

    @classmethod
    def from_checkpoint(cls, checkpoint: str | Path, **kw: Any) -> SiamRPNTracker:
        """A project checkpoint ``{'config': ..., 'state_dict': ...}`` (as ``pvtpp tracker train`` writes)."""
        from pvtpp.config import ConfigError, from_dict
        from pvtpp.models.siamrpn import (
            CheckpointError,
            SiamRPN,
            SiamRPNConfig,
            load_checkpoint_file,
            load_state_dict_strict,
        )

        obj = load_checkpoint_file(checkpoint)
        if not isinstance(obj, dict) or not isinstance(obj.get("config"), dict):
            raise CheckpointError(f"{checkpoint}: not a project SiamRPN checkpoint (no 'config' mapping)")
        try:
            cfg = from_dict(SiamRPNConfig, obj["config"], source=f"{checkpoint}[config]")
        except ConfigError as exc:
            raise CheckpointError(str(exc)) from exc
        model = SiamRPN(cfg)
        load_state_dict_strict(model, obj, where=str(checkpoint))
        return cls(model, **kw)

    @classmethod
    def mobilev2(cls, checkpoint: str | Path | None = None, **kw: Any) -> SiamRPNTracker:
        return cls.from_preset("siamrpn_mobilev2_l234_dwxcorr", checkpoint, **kw)

    @classmethod
    def r50(cls, checkpoint: str | Path | None = None, **kw: Any) -> SiamRPNTracker:
        return cls.from_preset("siamrpn_r50_l234_dwxcorr", checkpoint, **kw)

    @classmethod
    def tiny(
        cls, checkpoint: str | Path | None = None, num_threads: int | None = 1, **kw: Any
    ) -> SiamRPNTracker:
        """The project's trained default; ``checkpoint`` defaults to the shipped weights.

        It runs single-threaded by default: the network is small, and on a busy 2-core CPU torch's
        intra-op threads cost far more in contention than they gain (35 ms vs 700 ms per frame
        measured at load average 8).
        """
        return cls.from_checkpoint(checkpoint or DEFAULT_TINY_WEIGHTS, num_threads=num_threads, **kw)

    # ----- tracking ------------------------------------------------------------------------------
    def _z_size(self) -> float:
        assert self.size is not None
        ctx = self.config.track.context_amount * float(np.sum(self.size))
        return float(np.sqrt((self.size[0] + ctx) * (self.size[1] + ctx)))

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

    def init(self, frame: np.ndarray, box: Box) -> None:
        _check_frame(frame, f"{type(self).__name__}.init")
        box = box.validated(f"{type(self).__name__}.init box")
        t = self.config.track
        self.center_pos = np.array([box.x_px + (box.w_px - 1) / 2, box.y_px + (box.h_px - 1) / 2])
        self.size = np.array([box.w_px, box.h_px])
        s_z = round(self._z_size())
        self.channel_average = np.mean(frame, axis=(0, 1))
        z_crop = get_subwindow(frame, self.center_pos, t.exemplar_size, s_z, self.channel_average)
        self._run(self.model.template, self._torch.from_numpy(z_crop))
        self._features = TrackerFeatures(template=self.model.zf[-1], search=None)

    def _convert_score(self, cls: Any) -> np.ndarray:
        score = cls.permute(1, 2, 3, 0).contiguous().view(2, -1).permute(1, 0)
        return self._torch.softmax(score, dim=1)[:, 1].numpy()

    def _convert_bbox(self, loc: Any) -> np.ndarray:
        delta = loc.permute(1, 2, 3, 0).contiguous().view(4, -1).numpy().copy()
        a = self.anchors
        delta[0, :] = delta[0, :] * a[:, 2] + a[:, 0]
        delta[1, :] = delta[1, :] * a[:, 3] + a[:, 1]
        delta[2, :] = np.exp(delta[2, :]) * a[:, 2]
        delta[3, :] = np.exp(delta[3, :]) * a[:, 3]
        return delta

    def set_search_centre(self, cx_px: float, cy_px: float) -> None:
        if self.center_pos is None:
            raise RuntimeError(f"{type(self).__name__}.set_search_centre called before init")
        if not (math.isfinite(cx_px) and math.isfinite(cy_px)):
            raise ValueError(f"{type(self).__name__}: search centre ({cx_px}, {cy_px}) is not finite")
        self.center_pos = np.array([float(cx_px), float(cy_px)])

    def track(self, frame: np.ndarray) -> TrackerOutput:
        if self.center_pos is None or self.size is None:
            raise RuntimeError(f"{type(self).__name__}.track called before init")
        _check_frame(frame, f"{type(self).__name__}.track")
        t = self.config.track
        s_z = self._z_size()
        scale_z = t.exemplar_size / s_z
        s_x = s_z * (t.instance_size / t.exemplar_size)
        x_crop = get_subwindow(frame, self.center_pos, t.instance_size, round(s_x), self.channel_average)
        outputs = self._run(self.model.track, self._torch.from_numpy(x_crop))
        score = self._convert_score(outputs["cls"])
        pred_bbox = self._convert_bbox(outputs["loc"])

        def change(r: np.ndarray) -> np.ndarray:
            return np.maximum(r, 1.0 / r)

        def sz(w: Any, h: Any) -> Any:
            pad = (w + h) * 0.5
            return np.sqrt((w + pad) * (h + pad))

        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            s_c = change(
                sz(pred_bbox[2, :], pred_bbox[3, :]) / sz(self.size[0] * scale_z, self.size[1] * scale_z)
            )
            r_c = change((self.size[0] / self.size[1]) / (pred_bbox[2, :] / pred_bbox[3, :]))
            penalty = np.exp(-(r_c * s_c - 1) * t.penalty_k)
        pscore = penalty * score
        pscore = pscore * (1 - t.window_influence) + self.window * t.window_influence
        pscore = np.where(np.isfinite(pscore), pscore, -np.inf)
        best_idx = int(np.argmax(pscore))
        bbox = pred_bbox[:, best_idx] / scale_z
        lr = penalty[best_idx] * score[best_idx] * t.lr
        cx = bbox[0] + self.center_pos[0]
        cy = bbox[1] + self.center_pos[1]
        width = self.size[0] * (1 - lr) + bbox[2] * lr
        height = self.size[1] * (1 - lr) + bbox[3] * lr
        if not all(np.isfinite([cx, cy, width, height])):
            raise FloatingPointError(
                f"{type(self).__name__}.track: network produced a non-finite box {[cx, cy, width, height]}"
            )
        unclipped = Box(float(cx) - width / 2, float(cy) - height / 2, float(width), float(height))
        im_h, im_w = frame.shape[:2]
        cx = max(0.0, min(float(cx), im_w))
        cy = max(0.0, min(float(cy), im_h))
        width = max(10.0, min(float(width), im_w))
        height = max(10.0, min(float(height), im_h))
        self.center_pos = np.array([cx, cy])
        self.size = np.array([width, height])
        self._features = TrackerFeatures(template=self.model.zf[-1], search=self.model.xf[-1])
        box = Box(cx - width / 2, cy - height / 2, width, height)
        return TrackerOutput(box, float(score[best_idx]), unclipped)

    def features(self) -> TrackerFeatures | None:
        return self._features
