"""SiamRPN++ tracker with pysot's tracking procedure (``SiamRPNTracker``) and predictor features.

``init`` crops the exemplar (context 0.5, resized to 127), ``track`` crops the instance (255) at
the last position, scores the 25 x 25 x 5 anchors, applies pysot's scale / aspect penalty
(``penalty_k``), cosine window (``window_influence``) and size learning rate (``lr``) and clips the
box to the image. The last neck level of the template (1 x 256 x 7 x 7) and of the search
region just tracked (1 x 256 x 31 x 31) come from that same forward pass (:meth:`features`).

The network runs behind :class:`SiamRPNNetwork` (crops in, scores and box deltas out;
:mod:`pvtpp.trackers.siamrpn_net`): torch (:class:`TorchSiamRPNNet`), ONNX Runtime in
:mod:`pvtpp.trackers.onnx_runtime`; the crops, the penalties and the box update are the same code
for both. :meth:`SiamRPNTracker.redetect` looks for a lost target in a wider region (the
``search.lost_instance_size_px`` of pysot's long-term tracker) without moving the track.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from pvtpp.trackers.base import Tracker, TrackerFeatures, check_bgr_frame
from pvtpp.trackers.search import DistractorMemory, Peak, SearchConfig, distractor_weights, find_peaks
from pvtpp.trackers.siamrpn_net import SearchRecord, SiamRPNNetwork, TorchSiamRPNNet
from pvtpp.types import Box, TrackerOutput

__all__ = [
    "SearchRecord",
    "SiamRPNNetwork",
    "SiamRPNTracker",
    "TorchSiamRPNNet",
    "get_subwindow",
    "load_project_model",
]

log = logging.getLogger(__name__)

#: the smallest init-frame score ``SearchConfig.relative_score`` divides by
MIN_SCORE_REFERENCE = 1e-3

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


def load_project_model(checkpoint: str | Path) -> Any:
    """The SiamRPN network of a project checkpoint ``{'config': ..., 'state_dict': ...}``."""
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
    return model


def _centre_crop(feature: Any, side: int) -> Any:
    """The central ``side`` x ``side`` cells of a 1 x C x N x N feature map (N >= side)."""
    n = int(feature.shape[-1])
    o = (n - side) // 2
    return feature[..., o : o + side, o : o + side]


class SiamRPNTracker(Tracker):
    """pysot's SiamRPN tracker around a :class:`pvtpp.models.siamrpn.SiamRPN` network.

    Build it with :meth:`from_preset` (``siamrpn_mobilev2_l234_dwxcorr``, ``siamrpn_r50_l234_dwxcorr``,
    ``siamrpn_tiny``) and an optional checkpoint, or :meth:`from_checkpoint` for a project
    checkpoint that carries its own config. ``net`` runs another backend (``model`` is then None).
    """

    name: ClassVar[str] = "siamrpn"
    provides_features: ClassVar[bool] = True
    accepts_search_centre: ClassVar[bool] = True
    accepts_search_box: ClassVar[bool] = True
    can_redetect: ClassVar[bool] = True
    runs_on_torch_device: ClassVar[bool] = True

    def __init__(
        self,
        model: Any = None,
        num_threads: int | None = None,
        search: SearchConfig | None = None,
        *,
        net: SiamRPNNetwork | None = None,
    ) -> None:
        self.net = net if net is not None else TorchSiamRPNNet(model, num_threads)
        self.model = model
        self.config = self.net.config
        self.search = search or SearchConfig()
        a = self.config.anchor
        self.anchor_num = len(a.ratios) * len(a.scales)
        self._geometry_cache: dict[int, tuple[int, np.ndarray, np.ndarray]] = {}
        self.score_size, self.window, self.anchors = self._geometry(self.config.track.instance_size)
        self.num_threads = num_threads
        self.center_pos: np.ndarray | None = None
        self.size: np.ndarray | None = None
        self.channel_average: np.ndarray | None = None
        self._features: TrackerFeatures | None = None
        #: True while the next search is the wide, long-term one (``search.long_term``)
        self.lost = False
        self.distractors = DistractorMemory(max_unseen=self.search.distractor_frames)
        self._search_side = 0  # side of the last normal search's feature map (what predictors read)
        self.score_reference = 1.0  # scores are reported divided by this (SearchConfig.relative_score)
        #: the last :meth:`track`'s search and choice (None before the first)
        self.last_search: SearchRecord | None = None
        #: consecutive confident frames since the exemplar was last set (``search.template_update``)
        self._confident_run = 0
        #: exemplar updates since :meth:`init`
        self.template_updates = 0

    def _geometry(self, instance_size: int) -> tuple[int, np.ndarray, np.ndarray]:
        """Score-map side, cosine window and anchors of a search region of ``instance_size`` pixels."""
        from pvtpp.models.siamrpn_config import tracking_anchors

        if instance_size not in self._geometry_cache:
            t, a = self.config.track, self.config.anchor
            size = (instance_size - t.exemplar_size) // a.stride + 1 + t.base_size
            hanning = np.hanning(size)
            window = np.tile(np.outer(hanning, hanning).flatten(), self.anchor_num)
            self._geometry_cache[instance_size] = (size, window, tracking_anchors(a, size))
        return self._geometry_cache[instance_size]

    def use_device(self, device: str) -> None:
        if not isinstance(self.net, TorchSiamRPNNet):
            raise NotImplementedError(f"tracker {self.name!r} does not run on a torch device")
        self.net.use_device(device)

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
        return cls(load_project_model(checkpoint), **kw)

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
    def _z_size(self, size: np.ndarray | None = None) -> float:
        size = self.size if size is None else size
        assert size is not None
        ctx = self.config.track.context_amount * float(np.sum(size))
        return float(np.sqrt((size[0] + ctx) * (size[1] + ctx)))

    def _penalty(self, pred_bbox: np.ndarray, size: np.ndarray, scale_z: float) -> np.ndarray:
        """pysot's scale / aspect-ratio penalty of each anchor's box against a target of ``size``."""

        def change(r: np.ndarray) -> np.ndarray:
            return np.maximum(r, 1.0 / r)

        def sz(w: Any, h: Any) -> Any:
            pad = (w + h) * 0.5
            return np.sqrt((w + pad) * (h + pad))

        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            s_c = change(sz(pred_bbox[2, :], pred_bbox[3, :]) / sz(size[0] * scale_z, size[1] * scale_z))
            r_c = change((size[0] / size[1]) / (pred_bbox[2, :] / pred_bbox[3, :]))
            return np.exp(-(r_c * s_c - 1) * self.config.track.penalty_k)

    def init(self, frame: np.ndarray, box: Box) -> None:
        _check_frame(frame, f"{type(self).__name__}.init")
        box = box.validated(f"{type(self).__name__}.init box")
        self.center_pos = np.array([box.x_px + (box.w_px - 1) / 2, box.y_px + (box.h_px - 1) / 2])
        self.size = np.array([box.w_px, box.h_px])
        self.channel_average = np.mean(frame, axis=(0, 1))
        self._features = TrackerFeatures(
            template=self._network_template(self._exemplar_crop(frame)), search=None
        )
        self.lost = False
        self._confident_run = 0
        self.template_updates = 0
        self.distractors.clear()
        self.score_reference = 1.0
        if self.search.relative_score:  # the target's own score on its init frame: 1.0 from now on
            centre, size, features = self.center_pos, self.size, self._features
            reference = self.track(frame).score
            self.center_pos, self.size, self._features = centre, size, features
            self.lost = False
            self.distractors.clear()
            self.score_reference = max(reference, MIN_SCORE_REFERENCE)

    # ----- the network (the one place it is called: self.net, torch or ONNX Runtime) -------------
    def _network_template(self, z_crop: np.ndarray) -> Any:
        """Run the template branch on a 1 x 3 x 127 x 127 crop; returns the last neck level."""
        self.net.template(z_crop)
        return self.net.features().template

    def _network_track(self, x_crop: np.ndarray) -> tuple[np.ndarray, np.ndarray, Any]:
        """Run the search branch on a 1 x 3 x S x S crop: ``(scores, deltas, search feature)``, the
        per-anchor foreground scores (N), box deltas (4 x N) and the last neck level of the crop."""
        score, delta = self.net.search(x_crop)
        return score, delta, self.net.features().search

    def _convert_bbox(self, delta: np.ndarray, anchors: np.ndarray | None = None) -> np.ndarray:
        a = self.anchors if anchors is None else anchors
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

    def set_search_box(self, box: Box) -> None:
        """Search the next :meth:`track` around ``box``, centre and size (the template is kept): an
        owner that refused the last boxes puts the tracker back on the last one it trusted."""
        box = box.validated(f"{type(self).__name__}.set_search_box box")
        self.set_search_centre(box.cx_px, box.cy_px)
        self.size = np.array([box.w_px, box.h_px])

    def track(self, frame: np.ndarray) -> TrackerOutput:
        if self.center_pos is None or self.size is None:
            raise RuntimeError(f"{type(self).__name__}.track called before init")
        _check_frame(frame, f"{type(self).__name__}.track")
        t, lt = self.config.track, self.search
        wide = lt.long_term and self.lost
        instance_size = lt.lost_instance_size_px if wide else t.instance_size
        score_size, window, anchors = self._geometry(instance_size)
        s_z = self._z_size()
        scale_z = t.exemplar_size / s_z
        s_x = s_z * (instance_size / t.exemplar_size)
        x_crop = get_subwindow(frame, self.center_pos, instance_size, round(s_x), self.channel_average)
        score, delta, search_feature = self._network_track(x_crop)
        pred_bbox = self._convert_bbox(delta, anchors)
        penalty = self._penalty(pred_bbox, self.size, scale_z)
        pscore = penalty * score
        influence = lt.lost_window_influence if wide else t.window_influence
        pscore = pscore * (1 - influence) + window * influence
        pscore = np.where(np.isfinite(pscore), pscore, -np.inf)
        peaks: list[Peak] = []
        if lt.distractor_aware:
            pscore, peaks = self._weigh_distractors(pscore, penalty * score, pred_bbox, scale_z, score_size)
        best_idx = int(np.argmax(pscore))
        self.last_search = SearchRecord(
            best_idx,
            float(self.center_pos[0]),
            float(self.center_pos[1]),
            round(s_x),
            instance_size,
            score_size,
        )
        bbox = pred_bbox[:, best_idx] / scale_z
        lr = penalty[best_idx] * score[best_idx] * t.lr
        best_score = min(1.0, float(score[best_idx]) / self.score_reference)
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
        confident = best_score >= lt.confidence_low
        if not lt.long_term or confident:  # pysot's long-term tracker keeps its state when unsure
            if lt.distractor_aware and confident:
                self._remember_distractors(peaks, best_idx, (cx, cy), scale_z)
            self.center_pos = np.array([cx, cy])
            self.size = np.array([width, height])
        if lt.long_term:
            if not confident:
                self.lost = True
            elif best_score > lt.confidence_high:
                self.lost = False
        if wide:  # the centre of a wide search's features covers the normal search region
            search_feature = _centre_crop(search_feature, self._search_side)
        else:
            self._search_side = int(search_feature.shape[-1])
        assert self._features is not None
        template = self._features.template
        if lt.template_update.rate > 0 and not wide:
            template = self._update_template(frame, best_score, template)
        self._features = TrackerFeatures(template=template, search=search_feature)
        return TrackerOutput(Box(cx - width / 2, cy - height / 2, width, height), best_score, unclipped)

    def _exemplar_crop(self, frame: np.ndarray) -> np.ndarray:
        """pysot's template crop at the current box: ``exemplar_size`` square of side ``round(s_z)``."""
        t = self.config.track
        return get_subwindow(
            frame, self.center_pos, t.exemplar_size, round(self._z_size()), self.channel_average
        )

    def _update_template(self, frame: np.ndarray, best_score: float, template: Any) -> Any:
        """Blend the exemplar with one cropped at the tracked box after a run of confident frames
        (``search.template_update``); returns the last level's template features."""
        update = self.search.template_update
        self._confident_run = self._confident_run + 1 if best_score >= update.min_score else 0
        if self._confident_run < update.frames:
            return template
        self._confident_run = 0
        self.net.blend_template(self._exemplar_crop(frame), update.rate)
        self.template_updates += 1
        return self.net.features().template

    # ----- re-detection (Tracker.redetect) -------------------------------------------------------------
    def redetect(self, frame: np.ndarray, around: Box, widen: float) -> list[TrackerOutput]:
        """Candidates for a lost target around ``around`` (centre and size), best first.

        The search region grows with ``widen`` (0..1) from the normal instance size to
        ``search.lost_instance_size_px`` (pysot's long-term 831: 3.3 times as wide), on the stride's
        grid; the cosine window is almost flat (``search.lost_window_influence``), the scale and
        aspect penalty is against ``around``'s size, and each of the strongest peaks
        (``search.max_peaks``, at least ``search.distractor_ratio`` of the best) is a candidate box,
        sized by the tracker's own rule. The track is not moved: the next :meth:`track` searches
        where it would have."""
        if self.channel_average is None:
            raise RuntimeError(f"{type(self).__name__}.redetect called before init")
        _check_frame(frame, f"{type(self).__name__}.redetect")
        around = around.validated(f"{type(self).__name__}.redetect box")
        t, lt = self.config.track, self.search
        stride = self.config.anchor.stride
        steps = round(
            min(max(float(widen), 0.0), 1.0) * (lt.lost_instance_size_px - t.instance_size) / stride
        )
        instance_size = t.instance_size + steps * stride
        score_size, window, anchors = self._geometry(instance_size)
        centre = np.array([around.x_px + (around.w_px - 1) / 2, around.y_px + (around.h_px - 1) / 2])
        size = np.array([around.w_px, around.h_px])
        s_z = self._z_size(size)
        scale_z = t.exemplar_size / s_z
        x_crop = get_subwindow(
            frame, centre, instance_size, round(s_z * instance_size / t.exemplar_size), self.channel_average
        )
        score, delta, _ = self._network_track(x_crop)
        pred_bbox = self._convert_bbox(delta, anchors)
        penalty = self._penalty(pred_bbox, size, scale_z)
        pscore = penalty * score * (1 - lt.lost_window_influence) + window * lt.lost_window_influence
        pscore = np.where(np.isfinite(pscore), pscore, -np.inf)
        radius = max(2.0, 0.5 * float(np.sqrt(size[0] * size[1])) * scale_z / stride)
        centres = pred_bbox[:2, :] / scale_z + centre[:, None]
        peaks = find_peaks(
            pscore, centres, self.anchor_num, score_size, radius, lt.distractor_ratio, lt.max_peaks
        )
        im_h, im_w = frame.shape[:2]
        out = []
        for p in peaks:
            lr = penalty[p.index] * score[p.index] * t.lr
            w = size[0] * (1 - lr) + pred_bbox[2, p.index] / scale_z * lr
            h = size[1] * (1 - lr) + pred_bbox[3, p.index] / scale_z * lr
            if not all(np.isfinite([p.x_px, p.y_px, w, h])):
                continue
            cx, cy = max(0.0, min(p.x_px, im_w)), max(0.0, min(p.y_px, im_h))
            w, h = max(10.0, min(float(w), im_w)), max(10.0, min(float(h), im_h))
            s = min(1.0, float(score[p.index]) / self.score_reference)
            out.append(TrackerOutput(Box(cx - w / 2, cy - h / 2, w, h), s))
        return out

    # ----- distractors (pvtpp.trackers.search) ---------------------------------------------------------
    def _peak_radius_cells(self, scale_z: float) -> float:
        assert self.size is not None
        return max(
            2.0, 0.5 * float(np.sqrt(self.size[0] * self.size[1])) * scale_z / self.config.anchor.stride
        )

    def _gate_px(self) -> float:
        assert self.size is not None
        return self.search.distractor_gate * float(np.hypot(self.size[0], self.size[1]))

    def _weigh_distractors(
        self, pscore: np.ndarray, raw: np.ndarray, pred_bbox: np.ndarray, scale_z: float, score_size: int
    ) -> tuple[np.ndarray, list[Peak]]:
        """``pscore`` with the cells of peaks that sit on a remembered distractor scaled down, and
        this frame's peaks (of the penalised appearance score ``raw``)."""
        assert self.center_pos is not None
        lt = self.search
        centres = pred_bbox[:2, :] / scale_z + self.center_pos[:, None]
        raw = np.where(np.isfinite(raw), raw, -np.inf)
        radius = self._peak_radius_cells(scale_z)
        peaks = find_peaks(
            raw, centres, self.anchor_num, score_size, radius, lt.distractor_ratio, lt.max_peaks
        )
        predicted = self.distractors.predictions()
        if not predicted or len(peaks) < 2:
            return pscore, peaks
        prior = (float(self.center_pos[0]), float(self.center_pos[1]))
        weights = distractor_weights(peaks, prior, predicted, self._gate_px(), lt.distractor_penalty)
        if np.all(weights == 1.0):
            return pscore, peaks
        cells = np.ones((score_size, score_size))
        rows, cols = np.mgrid[0:score_size, 0:score_size]
        for p, w in zip(peaks, weights):
            if w != 1.0:
                r, c = divmod(p.index % (score_size * score_size), score_size)
                cells[(rows - r) ** 2 + (cols - c) ** 2 < radius**2] = w
        return pscore * np.tile(cells.flatten(), self.anchor_num), peaks

    def _remember_distractors(
        self, peaks: list[Peak], best_idx: int, chosen_px: tuple[float, float], scale_z: float
    ) -> None:
        """The peaks away from the chosen box become (or update) the remembered distractors."""
        assert self.size is not None
        keep = float(np.hypot(self.size[0], self.size[1])) * 0.5
        others = [
            (p.x_px, p.y_px)
            for p in peaks
            if p.index != best_idx and np.hypot(p.x_px - chosen_px[0], p.y_px - chosen_px[1]) > keep
        ]
        self.distractors.gate_px = self._gate_px()
        self.distractors.update(others)

    def features(self) -> TrackerFeatures | None:
        return self._features
