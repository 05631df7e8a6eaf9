"""SiamMask tracker (pysot ``SiamMaskTracker``) around :class:`pvtpp.models.siammask.SiamMask`.

``track`` is SiamRPN++'s search (:class:`~pvtpp.trackers.siamrpn.SiamRPNTracker`, with
``siammask_r50_l3``'s ``cfg.TRACK``: penalty_k 0.1, window_influence 0.41, lr 0.32), then, as pysot:

1. the refine module's 127 x 127 mask at the chosen anchor's cell (sigmoid);
2. the mask warped back into the frame: it covers the exemplar-sized square
   (``s * 127`` px, ``s`` = search side / instance size) whose corner is the crop's corner plus
   ``(col - base_size / 2) * stride * s`` (and the same for rows), bilinear, zero outside;
3. pixels above ``mask.threshold`` (0.15), the largest external contour (area > 100 px^2), its
   minimum-area rotated rectangle (``cv2.minAreaRect``, four corners by ``cv2.boxPoints``); an empty
   mask gives the corners of the tracker's box.

pysot's ``SiamMaskTracker.track`` returns the RPN box as ``bbox`` (what its OPE benchmarks, and PVT++'s
``siamrpn_tracker_f`` for SiamMask, score) and the rotated rectangle as ``polygon`` (VOT). Here
``box_from="rpn"`` (the default) returns pysot's ``bbox``; ``box_from="mask"`` returns the
polygon's axis-aligned bounds (clipped to the frame). Either way the tracker's state (search centre
and size) follows the RPN box, as pysot's. :attr:`SiamMaskTracker.last_mask` holds the frame's
mask, polygon and mask box.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from pvtpp.trackers.opencv import TrackerUnavailableError
from pvtpp.trackers.search import SearchConfig
from pvtpp.trackers.siamrpn import SearchRecord, SiamRPNTracker, TorchSiamRPNNet
from pvtpp.types import Box, TrackerOutput

__all__ = [
    "BOX_SOURCES",
    "CheckpointRequiredError",
    "MaskResult",
    "SiamMaskTracker",
    "TorchSiamMaskNet",
    "mask_box",
    "mask_in_frame",
    "mask_polygon",
]

log = logging.getLogger(__name__)

#: where the output box comes from: pysot's RPN ``bbox``, or the mask polygon's bounds
BOX_SOURCES = ("rpn", "mask")


class CheckpointRequiredError(TrackerUnavailableError):
    """A tracker id without shipped weights was built without a checkpoint."""


@dataclass(frozen=True)
class MaskResult:
    """The mask of one ``track``: ``mask`` (H x W float32 probabilities in the frame), ``polygon_px``
    (4 x 2 corners, x then y), ``from_contour`` (False when the mask was empty and the corners are
    the tracker's box) and ``box`` (the polygon's axis-aligned bounds, clipped to the frame)."""

    mask: np.ndarray
    polygon_px: np.ndarray
    from_contour: bool
    box: Box


class TorchSiamMaskNet(TorchSiamRPNNet):
    """:class:`TorchSiamRPNNet` plus the refine module's mask at one score-map cell."""

    def mask(self, row: int, col: int) -> np.ndarray:
        """The refined mask (out x out probabilities) at cell (``row``, ``col``) of the last search."""
        logits = self._run(self.model.mask_refine, (row, col))
        side = self.config.mask.output_size_px
        return self._torch.sigmoid(logits).reshape(side, side).numpy()


def mask_in_frame(
    mask: np.ndarray, search: SearchRecord, row: int, col: int, config: Any, frame_hw: tuple[int, int]
) -> np.ndarray:
    """pysot's ``_crop_back``: the cell's ``out x out`` mask warped into an H x W frame (zero outside).

    ``config``: the network's (``track``, ``anchor``, ``mask``); ``search``: where the crop was cut.
    """
    import cv2

    t, stride, out = config.track, config.anchor.stride, config.mask.output_size_px
    s = search.side_px / search.instance_size_px
    x0 = search.centre_x_px - search.side_px / 2 + (col - t.base_size / 2) * stride * s
    y0 = search.centre_y_px - search.side_px / 2 + (row - t.base_size / 2) * stride * s
    k = out / (s * t.exemplar_size)
    im_h, im_w = frame_hw
    back = (-x0 * k, -y0 * k, im_w * k, im_h * k)
    a, b = (im_w - 1) / back[2], (im_h - 1) / back[3]
    mapping = np.array([[a, 0.0, -a * back[0]], [0.0, b, -b * back[1]]], dtype=np.float64)
    return cv2.warpAffine(
        mask, mapping, (im_w, im_h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0
    )


def mask_polygon(mask: np.ndarray, threshold: float, min_area_px2: float) -> np.ndarray | None:
    """The 4 x 2 corners of the largest contour's minimum-area rectangle; None if no contour exceeds
    ``min_area_px2`` (pysot's ``_mask_post_processing``)."""
    import cv2

    target = (mask > threshold).astype(np.uint8)
    contours = cv2.findContours(target, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[-2]
    if not contours:
        return None
    areas = [cv2.contourArea(c) for c in contours]
    if np.max(areas) <= min_area_px2:
        return None
    polygon = contours[int(np.argmax(areas))].reshape(-1, 2)
    return np.asarray(cv2.boxPoints(cv2.minAreaRect(polygon)), dtype=np.float64)


def mask_box(polygon: np.ndarray, frame_hw: tuple[int, int]) -> Box:
    """The axis-aligned bounds of ``polygon`` (N x 2, x then y), clipped to the frame."""
    im_h, im_w = frame_hw
    x1, y1 = max(0.0, float(polygon[:, 0].min())), max(0.0, float(polygon[:, 1].min()))
    x2, y2 = min(float(im_w), float(polygon[:, 0].max())), min(float(im_h), float(polygon[:, 1].max()))
    return Box(x1, y1, max(x2 - x1, 1.0), max(y2 - y1, 1.0))


def _corners(box: Box) -> np.ndarray:
    x1, y1, x2, y2 = box.x_px, box.y_px, box.x_px + box.w_px, box.y_px + box.h_px
    return np.array([[x1, y1], [x2, y1], [x2, y2], [x1, y2]], dtype=np.float64)


class SiamMaskTracker(SiamRPNTracker):
    """pysot's ``SiamMaskTracker`` (see the module doc); ``box_from``: ``"rpn"`` or ``"mask"``."""

    name: ClassVar[str] = "siammask"
    #: its mask branch reads the network's features on the CPU
    runs_on_torch_device: ClassVar[bool] = False

    def __init__(
        self,
        model: Any,
        num_threads: int | None = None,
        search: SearchConfig | None = None,
        *,
        box_from: str = "rpn",
    ) -> None:
        if box_from not in BOX_SOURCES:
            raise ValueError(f"box_from: {box_from!r} is not one of {', '.join(BOX_SOURCES)}")
        super().__init__(model, num_threads, search, net=TorchSiamMaskNet(model, num_threads))
        self.box_from = box_from
        #: the last ``track``'s mask, polygon and mask box (None before the first)
        self.last_mask: MaskResult | None = None

    @classmethod
    def r50(cls, checkpoint: str | Path | None = None, **kw: Any) -> SiamMaskTracker:
        """``siammask-r50-v1``: pysot's ``siammask_r50_l3`` from a pysot / PVT++ checkpoint (required)."""
        from pvtpp.models.siammask import SiamMask
        from pvtpp.models.siamrpn import load_checkpoint_file, load_state_dict_strict

        if checkpoint is None:
            raise CheckpointRequiredError(
                "siammask-r50-v1 needs checkpoint=FILE (a pysot / PVT++ siammask_r50_l3 .pth); "
                "no SiamMask weights are shipped and random ones track nothing"
            )
        model = SiamMask()
        load_state_dict_strict(model, load_checkpoint_file(checkpoint), where=str(checkpoint))
        return cls(model, **kw)

    def init(self, frame: np.ndarray, box: Box) -> None:
        self.last_mask = None
        super().init(frame, box)

    def track(self, frame: np.ndarray) -> TrackerOutput:
        out = super().track(frame)
        search = self.last_search
        assert search is not None
        _anchor, row, col = np.unravel_index(
            search.best_index, (self.anchor_num, search.score_size, search.score_size)
        )
        cfg = self.config
        hw = (int(frame.shape[0]), int(frame.shape[1]))
        mask = mask_in_frame(self.net.mask(int(row), int(col)), search, int(row), int(col), cfg, hw)
        polygon = mask_polygon(mask, cfg.mask.threshold, cfg.mask.min_contour_area_px2)
        found = polygon is not None
        corners = polygon if polygon is not None else _corners(out.box)
        self.last_mask = MaskResult(mask, corners, found, mask_box(corners, hw))
        if self.box_from == "mask":
            return TrackerOutput(self.last_mask.box, out.score)  # a mask box has no unclipped form
        return out
