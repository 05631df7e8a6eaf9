"""Backbones with pysot's layouts and forward semantics (state-dict compatible).

* :class:`MobileNetV2` -- pysot ``mobilenetv2`` (stride 8 with dilated later layers, ``layer0``..``layer7``).
* :class:`ResNet50Atrous` -- pysot ``resnet50`` from ``resnet_atrous.py`` (``conv1``, ``layer1``..``layer4``).

Both take raw 0-255 pixel values (B x 3 x H x W, BGR, as pysot feeds them) and return the list of
``used_layers`` outputs (a single tensor when only one layer is used). A 127 px template gives
15 x 15 maps, a 255 px search region 31 x 31.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

__all__ = ["BACKBONES", "InvertedResidual", "MobileNetV2", "ResNet50Atrous", "build_backbone"]


def _conv_bn(inp: int, oup: int, stride: int, padding: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(inp, oup, 3, stride, padding, bias=False), nn.BatchNorm2d(oup), nn.ReLU6(inplace=True)
    )


class InvertedResidual(nn.Module):
    """MobileNetV2 block; padding ``2 - stride`` (``dilation`` when dilated), as pysot."""

    def __init__(self, inp: int, oup: int, stride: int, expand_ratio: int, dilation: int = 1) -> None:
        super().__init__()
        self.stride = stride
        self.use_res_connect = stride == 1 and inp == oup
        padding = dilation if dilation > 1 else 2 - stride
        hidden = inp * expand_ratio
        self.conv = nn.Sequential(
            nn.Conv2d(inp, hidden, 1, 1, 0, bias=False),
            nn.BatchNorm2d(hidden),
            nn.ReLU6(inplace=True),
            nn.Conv2d(hidden, hidden, 3, stride, padding, dilation=dilation, groups=hidden, bias=False),
            nn.BatchNorm2d(hidden),
            nn.ReLU6(inplace=True),
            nn.Conv2d(hidden, oup, 1, 1, 0, bias=False),
            nn.BatchNorm2d(oup),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.use_res_connect:
            return x + self.conv(x)
        return self.conv(x)


#: (expansion t, channels c, repeats n, stride s, dilation d) per layer 1..7 (pysot's dilated layout)
MOBILENETV2_SETTING: tuple[tuple[int, int, int, int, int], ...] = (
    (1, 16, 1, 1, 1),
    (6, 24, 2, 2, 1),
    (6, 32, 3, 2, 1),
    (6, 64, 4, 1, 2),
    (6, 96, 3, 1, 2),
    (6, 160, 3, 1, 4),
    (6, 320, 1, 1, 4),
)


class MobileNetV2(nn.Module):
    """pysot's MobileNetV2 (``width_mult`` 1.4 in ``siamrpn_mobilev2_l234_dwxcorr``).

    ``setting`` may be shortened or slimmed (the project's tiny tracker uses it); layers past the
    last used one are not built. With pysot's defaults the modules and keys equal pysot's.
    """

    def __init__(
        self,
        width_mult: float = 1.0,
        used_layers: Sequence[int] = (3, 5, 7),
        setting: Sequence[Sequence[int]] = MOBILENETV2_SETTING,
        stem_channels: int = 32,
    ) -> None:
        super().__init__()
        self.used_layers = [int(i) for i in used_layers]
        if not self.used_layers or min(self.used_layers) < 0 or max(self.used_layers) > len(setting):
            raise ValueError(f"used_layers {self.used_layers} must lie in 0..{len(setting)}")
        n_layers = max(self.used_layers)
        input_channel = int(stem_channels * width_mult)
        self.add_module("layer0", _conv_bn(3, input_channel, 2, 0))
        self.channels: list[int] = [input_channel]
        last_dilation = 1
        for idx, (t, c, n, s, d) in enumerate(setting[:n_layers], start=1):
            output_channel = int(c * width_mult)
            layers = []
            for i in range(n):
                if i == 0:
                    dd = d if d == last_dilation else max(d // 2, 1)
                    layers.append(InvertedResidual(input_channel, output_channel, s, t, dd))
                else:
                    layers.append(InvertedResidual(input_channel, output_channel, 1, t, d))
                input_channel = output_channel
            last_dilation = d
            self.add_module(f"layer{idx}", nn.Sequential(*layers))
            self.channels.append(output_channel)
        self.n_layers = n_layers

    @property
    def out_channels(self) -> list[int]:
        return [self.channels[i] for i in self.used_layers]

    def forward(self, x: torch.Tensor) -> torch.Tensor | list[torch.Tensor]:
        outputs = []
        for idx in range(self.n_layers + 1):
            x = getattr(self, f"layer{idx}")(x)
            outputs.append(x)
        out = [outputs[i] for i in self.used_layers]
        return out[0] if len(out) == 1 else out


class Bottleneck(nn.Module):
    """ResNet bottleneck with pysot's atrous padding rules."""

    expansion = 4

    def __init__(
        self,
        inplanes: int,
        planes: int,
        stride: int = 1,
        downsample: nn.Module | None = None,
        dilation: int = 1,
    ) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, kernel_size=1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        padding = 2 - stride
        if downsample is not None and dilation > 1:
            dilation = dilation // 2
            padding = dilation
        if stride != 1 and dilation != 1:
            raise ValueError("stride and dilation cannot both differ from 1")
        if dilation > 1:
            padding = dilation
        self.conv2 = nn.Conv2d(
            planes, planes, kernel_size=3, stride=stride, padding=padding, bias=False, dilation=dilation
        )
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = nn.Conv2d(planes, planes * 4, kernel_size=1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * 4)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample
        self.stride = stride

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        residual = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + residual)


class ResNet50Atrous(nn.Module):
    """pysot's ``resnet50`` (layers 3 and 4 dilated instead of strided; outputs at stride 8)."""

    def __init__(self, used_layers: Sequence[int] = (2, 3, 4), layers: Sequence[int] = (3, 4, 6, 3)) -> None:
        super().__init__()
        self.used_layers = [int(i) for i in used_layers]
        if not self.used_layers or min(self.used_layers) < 0 or max(self.used_layers) > 4:
            raise ValueError(f"used_layers {self.used_layers} must lie in 0..4")
        self.inplanes = 64
        self.conv1 = nn.Conv2d(3, 64, kernel_size=7, stride=2, padding=0, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        self.layer1 = self._make_layer(64, layers[0])
        self.layer2 = self._make_layer(128, layers[1], stride=2)
        self.has_layer3 = 3 in self.used_layers
        self.has_layer4 = 4 in self.used_layers
        if self.has_layer3:
            self.layer3 = self._make_layer(256, layers[2], stride=1, dilation=2)
        if self.has_layer4:
            self.layer4 = self._make_layer(512, layers[3], stride=1, dilation=4)
        self.channels = [64, 256, 512, 1024, 2048]

    @property
    def out_channels(self) -> list[int]:
        return [self.channels[i] for i in self.used_layers]

    def _make_layer(self, planes: int, blocks: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
        downsample = None
        out = planes * Bottleneck.expansion
        if stride != 1 or self.inplanes != out:
            if stride == 1 and dilation == 1:
                downsample = nn.Sequential(
                    nn.Conv2d(self.inplanes, out, kernel_size=1, stride=stride, bias=False),
                    nn.BatchNorm2d(out),
                )
            else:
                dd, padding = (dilation // 2, dilation // 2) if dilation > 1 else (1, 0)
                downsample = nn.Sequential(
                    nn.Conv2d(
                        self.inplanes,
                        out,
                        kernel_size=3,
                        stride=stride,
                        bias=False,
                        padding=padding,
                        dilation=dd,
                    ),
                    nn.BatchNorm2d(out),
                )
        layers = [Bottleneck(self.inplanes, planes, stride, downsample, dilation=dilation)]
        self.inplanes = out
        layers.extend(Bottleneck(self.inplanes, planes, dilation=dilation) for _ in range(1, blocks))
        return nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor | list[torch.Tensor]:
        x = self.conv1(x)
        x_ = self.relu(self.bn1(x))
        x = self.maxpool(x_)
        p1 = self.layer1(x)
        p2 = self.layer2(p1)
        p3 = self.layer3(p2) if self.has_layer3 else p2
        p4 = self.layer4(p3) if self.has_layer4 else p3
        outs = [x_, p1, p2, p3, p4]
        out = [outs[i] for i in self.used_layers]
        return out[0] if len(out) == 1 else out


BACKBONES = {"mobilenetv2": MobileNetV2, "resnet50": ResNet50Atrous}


def build_backbone(type_: str, **kwargs: object) -> nn.Module:
    try:
        cls = BACKBONES[type_]
    except KeyError:
        raise ValueError(f"unknown backbone {type_!r} (known: {', '.join(sorted(BACKBONES))})") from None
    return cls(**kwargs)  # type: ignore[arg-type]
