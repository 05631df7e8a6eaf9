"""SiamRPN++ (pysot ``ModelBuilder`` semantics), its anchors, presets and checkpoint loading.

The network is ``backbone`` -> ``neck`` -> ``rpn_head`` with pysot's module names, so pysot model-zoo
files (``siamrpn_mobilev2_l234_dwxcorr``, ``siamrpn_r50_l234_dwxcorr``) and PVT++ release files load
strictly into it. :func:`load_state_dict_strict` accepts flat state dicts, ``{'state_dict': ...}``
wrappers and ``module.`` prefixes, drops PVT++'s ``predictor.*`` keys, and reports any missing,
unexpected or mis-shaped key by name.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from pvtpp.models.backbones import MobileNetV2, ResNet50Atrous
from pvtpp.models.necks import AdjustAllLayer
from pvtpp.models.rpn import MultiRPN
from pvtpp.models.siamrpn_config import (
    PRESETS,
    TINY_SETTING,
    AnchorConfig,
    BackboneConfig,
    NeckConfig,
    RPNConfig,
    SiamRPNConfig,
    TrackConfig,
    base_anchors,
    tracking_anchors,
)

__all__ = [
    "PRESETS",
    "TINY_SETTING",
    "AnchorConfig",
    "BackboneConfig",
    "CheckpointError",
    "NeckConfig",
    "RPNConfig",
    "SiamRPN",
    "SiamRPNConfig",
    "TrackConfig",
    "base_anchors",
    "extract_state_dict",
    "load_checkpoint_file",
    "load_state_dict_strict",
    "tracking_anchors",
]


class CheckpointError(ValueError):
    """A checkpoint that does not fit the model; the message names the file and the key."""


def build_backbone_from(cfg: BackboneConfig) -> nn.Module:
    if cfg.type == "mobilenetv2":
        kwargs: dict[str, Any] = {"width_mult": cfg.width_mult, "used_layers": cfg.used_layers}
        if cfg.setting:
            kwargs["setting"] = [tuple(int(v) for v in row) for row in cfg.setting]
        kwargs["stem_channels"] = cfg.stem_channels
        return MobileNetV2(**kwargs)
    if cfg.type == "resnet50":
        return ResNet50Atrous(used_layers=cfg.used_layers)
    raise ValueError(f"backbone.type: unknown backbone {cfg.type!r} (known: mobilenetv2, resnet50)")


class SiamRPN(nn.Module):
    """pysot's ``ModelBuilder`` for SiamRPN++: ``template(z)`` then ``track(x) -> {'cls', 'loc'}``.

    Inputs are B x 3 x H x W float tensors of raw 0-255 BGR pixel values. After ``template`` the
    neck's template levels are in ``zf``; after ``track`` the search levels are in ``xf`` (the last
    level of each is what PVT++'s visual predictors consume).
    """

    def __init__(self, config: SiamRPNConfig | None = None) -> None:
        super().__init__()
        self.config = config or SiamRPNConfig()
        c = self.config
        self.backbone = build_backbone_from(c.backbone)
        self.neck = AdjustAllLayer(c.neck.in_channels, c.neck.out_channels, c.neck.center_size)
        self.rpn_head = MultiRPN(c.rpn.anchor_num, c.rpn.in_channels, c.rpn.weighted, c.rpn.hidden or None)
        self.zf: list[torch.Tensor] | None = None
        self.xf: list[torch.Tensor] | None = None

    @staticmethod
    def _as_list(f: torch.Tensor | list[torch.Tensor]) -> list[torch.Tensor]:
        return [f] if isinstance(f, torch.Tensor) else list(f)

    def template(self, z: torch.Tensor) -> None:
        self.zf = self._as_list(self.neck(self.backbone(z)))

    def track(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        if self.zf is None:
            raise RuntimeError("SiamRPN.track called before template")
        self.xf = self._as_list(self.neck(self.backbone(x)))
        cls, loc = self.rpn_head(self.zf, self.xf)
        return {"cls": cls, "loc": loc}

    def forward(self, z: torch.Tensor, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Training forward: template and search batches -> (cls, loc)."""
        zf = self._as_list(self.neck(self.backbone(z)))
        xf = self._as_list(self.neck(self.backbone(x)))
        return self.rpn_head(zf, xf)

    @staticmethod
    def log_softmax(cls: torch.Tensor) -> torch.Tensor:
        """B x 2A x H x W -> B x A x H x W x 2 log-probabilities (pysot's layout)."""
        b, a2, h, w = cls.size()
        cls = cls.view(b, 2, a2 // 2, h, w).permute(0, 2, 3, 4, 1).contiguous()
        return F.log_softmax(cls, dim=4)


# ----- checkpoints ---------------------------------------------------------------------------------
_IGNORED_PREFIXES = ("predictor.",)


def extract_state_dict(obj: Any, where: str = "checkpoint") -> dict[str, torch.Tensor]:
    """The tracker's tensors from a flat / ``{'state_dict': ...}`` / ``{'model': ...}`` object.

    ``module.`` prefixes are stripped; ``predictor.*`` keys (PVT++ release files) are dropped.
    """
    if isinstance(obj, Mapping):
        for wrapper in ("state_dict", "model"):
            inner = obj.get(wrapper)
            if isinstance(inner, Mapping):
                obj = inner
                break
    if not isinstance(obj, Mapping):
        raise CheckpointError(
            f"{where}: expected a state dict (mapping of names to tensors), got {type(obj).__name__}"
        )
    out: dict[str, torch.Tensor] = {}
    for key, value in obj.items():
        if not isinstance(key, str):
            raise CheckpointError(f"{where}: key {key!r} is not a string")
        k = key[len("module.") :] if key.startswith("module.") else key
        if k.startswith(_IGNORED_PREFIXES):
            continue
        if not isinstance(value, torch.Tensor):
            raise CheckpointError(f"{where}: key {key!r} holds {type(value).__name__}, not a tensor")
        out[k] = value
    return out


def load_state_dict_strict(model: nn.Module, obj: Any, where: str = "checkpoint") -> None:
    """Load ``obj`` into ``model``; every key must be present, known and of the right shape.

    ``num_batches_tracked`` buffers may be absent (old pysot files lack them).
    """
    sd = extract_state_dict(obj, where)
    own = model.state_dict()
    missing = [k for k in own if k not in sd and not k.endswith("num_batches_tracked")]
    unexpected = [k for k in sd if k not in own]
    problems = []
    if missing:
        problems.append(
            f"missing keys ({len(missing)}): {', '.join(missing[:8])}{' ...' if len(missing) > 8 else ''}"
        )
    if unexpected:
        problems.append(
            f"unexpected keys ({len(unexpected)}): {', '.join(unexpected[:8])}{' ...' if len(unexpected) > 8 else ''}"
        )
    for k, v in sd.items():
        if k in own and tuple(v.shape) != tuple(own[k].shape):
            problems.append(f"key {k!r}: shape {list(v.shape)} in file, model expects {list(own[k].shape)}")
    for k, v in sd.items():
        if k in own and v.is_floating_point() and not torch.isfinite(v).all():
            problems.append(f"key {k!r}: holds non-finite values")
    if problems:
        raise CheckpointError(f"{where}: does not fit {type(model).__name__}: " + "; ".join(problems))
    full = {k: sd.get(k, own[k]) for k in own}
    model.load_state_dict(full, strict=True)


def load_checkpoint_file(path: str | Path) -> Any:
    """``torch.load`` with ``weights_only=True`` (no arbitrary pickled code runs)."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{p}: no such checkpoint file")
    try:
        return torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several unrelated types for bad files
        raise CheckpointError(f"{p}: cannot be read as a weights-only torch checkpoint: {exc}") from exc
