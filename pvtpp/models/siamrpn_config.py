"""SiamRPN++'s configuration (backbone, neck, RPN, anchors, pysot ``cfg.TRACK``), presets and anchors.

Torch-free, so that a tracker running an exported network (:mod:`pvtpp.trackers.onnx_runtime`) needs
neither torch nor the network's module; :mod:`pvtpp.models.siamrpn` re-exports every name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "PRESETS",
    "TINY_SETTING",
    "AnchorConfig",
    "BackboneConfig",
    "NeckConfig",
    "RPNConfig",
    "SiamRPNConfig",
    "TrackConfig",
    "base_anchors",
    "tracking_anchors",
]


@dataclass(frozen=True)
class BackboneConfig:
    type: str = "mobilenetv2"  # "mobilenetv2" | "resnet50"
    used_layers: list[int] = field(default_factory=lambda: [3, 5, 7])
    width_mult: float = 1.4  # mobilenetv2 only
    #: mobilenetv2 only: per-layer (t, c, n, s, d); empty = pysot's setting
    setting: list[list[int]] = field(default_factory=list)
    stem_channels: int = 32  # mobilenetv2 only


@dataclass(frozen=True)
class NeckConfig:
    in_channels: list[int] = field(default_factory=lambda: [44, 134, 448])
    out_channels: list[int] = field(default_factory=lambda: [256, 256, 256])
    center_size: int = 7


@dataclass(frozen=True)
class RPNConfig:
    anchor_num: int = 5
    in_channels: list[int] = field(default_factory=lambda: [256, 256, 256])
    weighted: bool = False
    #: hidden width of each depth-wise head; empty = the level's input width (pysot)
    hidden: list[int] = field(default_factory=list)


@dataclass(frozen=True)
class AnchorConfig:
    stride: int = 8
    ratios: list[float] = field(default_factory=lambda: [0.33, 0.5, 1.0, 2.0, 3.0])
    scales: list[float] = field(default_factory=lambda: [8.0])


@dataclass(frozen=True)
class TrackConfig:
    """pysot ``cfg.TRACK`` for the SiamRPN tracker."""

    penalty_k: float = 0.04
    window_influence: float = 0.4
    lr: float = 0.5
    exemplar_size: int = 127
    instance_size: int = 255
    base_size: int = 8
    context_amount: float = 0.5


@dataclass(frozen=True)
class SiamRPNConfig:
    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    neck: NeckConfig = field(default_factory=NeckConfig)
    rpn: RPNConfig = field(default_factory=RPNConfig)
    anchor: AnchorConfig = field(default_factory=AnchorConfig)
    track: TrackConfig = field(default_factory=TrackConfig)


#: slim MobileNetV2-style layout of the project's trained default (stride 8, 127 -> 15, 255 -> 31)
TINY_SETTING = [[1, 16, 1, 1, 1], [4, 24, 2, 2, 1], [4, 32, 2, 2, 1], [4, 48, 2, 1, 2]]

PRESETS: dict[str, SiamRPNConfig] = {
    "siamrpn_mobilev2_l234_dwxcorr": SiamRPNConfig(),
    "siamrpn_r50_l234_dwxcorr": SiamRPNConfig(
        backbone=BackboneConfig(type="resnet50", used_layers=[2, 3, 4]),
        neck=NeckConfig(in_channels=[512, 1024, 2048]),
        rpn=RPNConfig(weighted=True),
        track=TrackConfig(penalty_k=0.05, window_influence=0.42, lr=0.38),
    ),
    "siamrpn_tiny": SiamRPNConfig(
        backbone=BackboneConfig(
            type="mobilenetv2", used_layers=[4], width_mult=1.0, setting=TINY_SETTING, stem_channels=16
        ),
        neck=NeckConfig(in_channels=[48], out_channels=[256]),
        rpn=RPNConfig(in_channels=[256], hidden=[48]),
    ),
}


# ----- anchors -------------------------------------------------------------------------------------
def base_anchors(cfg: AnchorConfig) -> np.ndarray:
    """The A x 4 corner anchors around 0 (x1, y1, x2, y2), generated as pysot's ``Anchors``."""
    size = cfg.stride * cfg.stride
    rows = []
    for r in cfg.ratios:
        ws = int(math.sqrt(size * 1.0 / r))
        hs = int(ws * r)
        for s in cfg.scales:
            w, h = ws * s, hs * s
            rows.append([-w * 0.5, -h * 0.5, w * 0.5, h * 0.5])
    return np.asarray(rows, dtype=np.float32)


def tracking_anchors(cfg: AnchorConfig, score_size: int) -> np.ndarray:
    """(A * S * S) x 4 anchors (cx, cy, w, h) relative to the search centre, in pysot's order.

    Row ``a * S * S + y * S + x`` is anchor ``a`` at grid cell (x, y), the order in which the
    tracker flattens the RPN outputs.
    """
    anchor = base_anchors(cfg)
    x1, y1, x2, y2 = anchor[:, 0], anchor[:, 1], anchor[:, 2], anchor[:, 3]
    anchor = np.stack([(x1 + x2) * 0.5, (y1 + y2) * 0.5, x2 - x1, y2 - y1], 1)
    stride = cfg.stride
    anchor_num = anchor.shape[0]
    anchor = np.tile(anchor, score_size * score_size).reshape((-1, 4))
    ori = -(score_size // 2) * stride
    xx, yy = np.meshgrid(
        [ori + stride * dx for dx in range(score_size)], [ori + stride * dy for dy in range(score_size)]
    )
    xx = np.tile(xx.flatten(), (anchor_num, 1)).flatten()
    yy = np.tile(yy.flatten(), (anchor_num, 1)).flatten()
    anchor[:, 0], anchor[:, 1] = xx.astype(np.float32), yy.astype(np.float32)
    return anchor
