"""SiamMask (pysot ``siammask_r50_l3``): SiamRPN++ on ResNet-50 layer 3 plus a mask branch and its refine module.

The network is ``backbone`` -> ``neck`` -> ``rpn_head`` / ``mask_head``, and ``refine_head``, with pysot's
module names, so pysot / PVT++ ``siammask_r50_l3`` files load strictly
(:func:`pvtpp.models.siamrpn.load_state_dict_strict`). pysot's ``ModelBuilder`` semantics with
``cfg.MASK.MASK``:

* the backbone (:class:`~pvtpp.models.backbones.ResNet50Atrous`, ``used_layers [0, 1, 2, 3]``) gives
  four levels; the last (1024 channels, layer 3) goes through the neck (one ``AdjustLayer`` to 256,
  templates centre-cropped to 7 x 7), the first three (64 x 125, 256 x 63, 512 x 31 for a 255 crop)
  are kept for the refine module;
* ``rpn_head`` is one ``DepthwiseRPN`` (5 anchors), ``mask_head`` a depth-wise correlation
  (:class:`MaskCorr`) whose 3969 = 63 x 63 channels are a coarse mask per cell and whose correlation
  feature (256 x 25 x 25) is kept;
* :meth:`SiamMask.mask_refine` takes one score-map cell ``(row, col)`` and returns the refined
  127 x 127 mask logits (1 x 16129) of that cell, as pysot's ``Refine`` in test mode.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from pvtpp.models.backbones import ResNet50Atrous
from pvtpp.models.necks import AdjustAllLayer
from pvtpp.models.rpn import DepthwiseRPN, DepthwiseXCorr, xcorr_depthwise, xcorr_depthwise_shifted
from pvtpp.models.siamrpn_config import AnchorConfig, TrackConfig

__all__ = [
    "SIAMMASK_R50_L3",
    "MaskConfig",
    "MaskCorr",
    "Refine",
    "SiamMask",
    "SiamMaskConfig",
]


@dataclass(frozen=True)
class MaskConfig:
    """pysot ``cfg.MASK`` / ``cfg.TRACK`` mask settings."""

    hidden: int = 256
    #: the coarse mask's channels per cell (63 x 63)
    out_channels: int = 3969
    #: side of the refined mask (pysot ``TRACK.MASK_OUTPUT_SIZE``)
    output_size_px: int = 127
    #: a pixel is target when its probability exceeds this (pysot ``TRACK.MASK_THERSHOLD``)
    threshold: float = 0.15
    #: contours up to this area (px^2, in the image) are ignored (pysot's ``_mask_post_processing``)
    min_contour_area_px2: float = 100.0


@dataclass(frozen=True)
class SiamMaskConfig:
    """``siammask_r50_l3``: the backbone levels, neck widths, anchors, ``cfg.TRACK`` and the mask."""

    used_layers: list[int] = field(default_factory=lambda: [0, 1, 2, 3])
    neck_in_channels: int = 1024
    channels: int = 256
    center_size: int = 7
    anchor: AnchorConfig = field(default_factory=AnchorConfig)
    track: TrackConfig = field(
        default_factory=lambda: TrackConfig(penalty_k=0.1, window_influence=0.41, lr=0.32)
    )
    mask: MaskConfig = field(default_factory=MaskConfig)


#: pysot's ``experiments/siammask_r50_l3/config.yaml``
SIAMMASK_R50_L3 = SiamMaskConfig()


class MaskCorr(DepthwiseXCorr):
    """pysot's ``MaskCorr``: a depth-wise correlation head that also returns its correlation feature."""

    def forward(self, kernel: torch.Tensor, search: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:  # type: ignore[override]
        xcorr = xcorr_depthwise_shifted if self.export_form else xcorr_depthwise
        feature = xcorr(self.conv_search(search), self.conv_kernel(kernel))
        return self.head(feature), feature


def _two_convs(cin: int, mid: int, cout: int) -> nn.Sequential:
    """3x3 conv, ReLU, 3x3 conv, ReLU (padding 1, biased): keys ``0`` and ``2``."""
    return nn.Sequential(
        nn.Conv2d(cin, mid, 3, padding=1),
        nn.ReLU(inplace=True),
        nn.Conv2d(mid, cout, 3, padding=1),
        nn.ReLU(inplace=True),
    )


class Refine(nn.Module):
    """pysot's ``Refine`` (test mode): the cell's correlation feature, deconvolved to 15 x 15, is merged
    with backbone windows around the cell at 15, 31 and 61 px and upsampled (nearest) to 127 x 127.

    ``v0`` / ``v1`` / ``v2`` reduce the backbone levels (64 / 256 / 512 channels), ``h0`` / ``h1`` /
    ``h2`` the upsampled path, ``post0`` / ``post1`` / ``post2`` narrow it to one logit channel.
    """

    #: (padding, stride, window) of the backbone windows cut around a cell: levels 0, 1, 2
    WINDOWS: tuple[tuple[int, int, int], ...] = ((16, 4, 61), (8, 2, 31), (4, 1, 15))

    def __init__(self) -> None:
        super().__init__()
        self.v0 = _two_convs(64, 16, 4)
        self.v1 = _two_convs(256, 64, 16)
        self.v2 = _two_convs(512, 128, 32)
        self.h2 = _two_convs(32, 32, 32)
        self.h1 = _two_convs(16, 16, 16)
        self.h0 = _two_convs(4, 4, 4)
        self.deconv = nn.ConvTranspose2d(256, 32, 15, 15)
        self.post0 = nn.Conv2d(32, 16, 3, padding=1)
        self.post1 = nn.Conv2d(16, 4, 3, padding=1)
        self.post2 = nn.Conv2d(4, 1, 3, padding=1)

    @classmethod
    def windows(cls, levels: Sequence[torch.Tensor], pos: tuple[int, int]) -> list[torch.Tensor]:
        """The backbone windows of cell ``pos = (row, col)``: each level zero-padded, then a
        ``window`` x ``window`` slice starting at ``stride * pos``."""
        row, col = int(pos[0]), int(pos[1])
        out = []
        for level, (pad, stride, size) in zip(levels, cls.WINDOWS):
            padded = F.pad(level, [pad, pad, pad, pad])
            out.append(padded[:, :, stride * row : stride * row + size, stride * col : stride * col + size])
        return out

    def forward(
        self, levels: Sequence[torch.Tensor], corr_feature: torch.Tensor, pos: tuple[int, int]
    ) -> torch.Tensor:
        """Mask logits (B x 127*127) of cell ``pos`` from the three backbone levels and the correlation."""
        p0, p1, p2 = self.windows(levels, pos)
        p3 = corr_feature[:, :, int(pos[0]), int(pos[1])].reshape(-1, corr_feature.size(1), 1, 1)
        out = self.deconv(p3)
        out = self.post0(F.interpolate(self.h2(out) + self.v2(p2), size=(31, 31), mode="nearest"))
        out = self.post1(F.interpolate(self.h1(out) + self.v1(p1), size=(61, 61), mode="nearest"))
        out = self.post2(F.interpolate(self.h0(out) + self.v0(p0), size=(127, 127), mode="nearest"))
        return out.reshape(-1, 127 * 127)


class SiamMask(nn.Module):
    """pysot's ``ModelBuilder`` for ``siammask_r50_l3``: ``template(z)``, ``track(x)``, ``mask_refine(pos)``.

    Inputs are B x 3 x H x W float tensors of raw 0-255 BGR values. After ``template`` the neck's
    template level is ``zf[-1]`` (1 x 256 x 7 x 7); after ``track`` the neck's search level is
    ``xf[-1]`` (1 x 256 x 31 x 31; what PVT++'s visual predictors consume, as for SiamRPN++), the
    refine module's backbone levels are ``xf_refine`` (pysot's ``self.xf``) and the mask head's
    correlation is ``mask_corr_feature``.
    """

    def __init__(self, config: SiamMaskConfig | None = None) -> None:
        super().__init__()
        self.config = config or SIAMMASK_R50_L3
        c = self.config
        if c.mask.output_size_px != 127:
            raise ValueError(
                f"mask.output_size_px: the refine module gives 127 px masks, not {c.mask.output_size_px}"
            )
        anchor_num = len(c.anchor.ratios) * len(c.anchor.scales)
        self.backbone = ResNet50Atrous(used_layers=c.used_layers)
        self.neck = AdjustAllLayer([c.neck_in_channels], [c.channels], c.center_size)
        self.rpn_head = DepthwiseRPN(anchor_num, c.channels, c.channels)
        self.mask_head = MaskCorr(c.channels, c.mask.hidden, c.mask.out_channels)
        self.refine_head = Refine()
        self.zf: list[torch.Tensor] | None = None
        self.xf: list[torch.Tensor] | None = None
        self.xf_refine: list[torch.Tensor] | None = None
        self.mask_corr_feature: torch.Tensor | None = None

    def template(self, z: torch.Tensor) -> None:
        self.zf = [self.neck(self.backbone(z)[-1])]

    def track(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """``{'cls', 'loc', 'mask'}`` of a search crop (the mask head's coarse 3969-channel masks)."""
        if self.zf is None:
            raise RuntimeError("SiamMask.track called before template")
        levels = self.backbone(x)
        self.xf_refine = list(levels[:-1])
        xf = self.neck(levels[-1])
        self.xf = [xf]
        cls, loc = self.rpn_head(self.zf[-1], xf)
        mask, self.mask_corr_feature = self.mask_head(self.zf[-1], xf)
        return {"cls": cls, "loc": loc, "mask": mask}

    def mask_refine(self, pos: tuple[int, int]) -> torch.Tensor:
        """Refined mask logits (1 x 16129) at score-map cell ``pos = (row, col)`` of the last ``track``."""
        if self.xf_refine is None or self.mask_corr_feature is None:
            raise RuntimeError("SiamMask.mask_refine called before track")
        return self.refine_head(self.xf_refine, self.mask_corr_feature, pos)
