"""pysot's depth-wise cross-correlation RPN heads (``DepthwiseRPN``, ``MultiRPN``).

The correlation has two equal forms: :func:`xcorr_depthwise` (pysot's grouped ``F.conv2d`` with the
template as the kernel, what torch runs) and :func:`xcorr_depthwise_shifted` (a sum of shifted
element-wise products, only slicing, multiply and add, which exporters and TensorRT take with the
template as a graph input and the search size dynamic). They agree to float32 rounding, not bit for
bit, so the torch path keeps the conv form and :func:`use_export_xcorr` switches a model (a copy
about to be exported) to the shifted form.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

__all__ = [
    "DepthwiseRPN",
    "DepthwiseXCorr",
    "MultiRPN",
    "use_export_xcorr",
    "xcorr_depthwise",
    "xcorr_depthwise_shifted",
]


def xcorr_depthwise(x: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
    """Per-channel correlation of search ``x`` (B x C x H x W) with ``kernel`` (B x C x h x w)."""
    batch, channel = kernel.size(0), kernel.size(1)
    x = x.reshape(1, batch * channel, x.size(2), x.size(3))
    kernel = kernel.reshape(batch * channel, 1, kernel.size(2), kernel.size(3))
    out = F.conv2d(x, kernel, groups=batch * channel)
    return out.reshape(batch, channel, out.size(2), out.size(3))


def xcorr_depthwise_shifted(x: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
    """:func:`xcorr_depthwise` as ``sum over (u, v) of x[..., u:u+H', v:v+W'] * kernel[..., u, v]``.

    The kernel's size (h x w) is static (one term per tap); the search size may be symbolic.
    """
    kh, kw = int(kernel.size(2)), int(kernel.size(3))
    out_h = x.size(2) - kh + 1
    out_w = x.size(3) - kw + 1
    out = x[:, :, 0:out_h, 0:out_w] * kernel[:, :, 0:1, 0:1]
    for u in range(kh):
        for v in range(kw):
            if u == 0 and v == 0:
                continue
            out = out + x[:, :, u : u + out_h, v : v + out_w] * kernel[:, :, u : u + 1, v : v + 1]
    return out


class DepthwiseXCorr(nn.Module):
    #: the correlation's form: False = :func:`xcorr_depthwise` (torch), True = the shifted sum (export)
    export_form: bool = False

    def __init__(self, in_channels: int, hidden: int, out_channels: int, kernel_size: int = 3) -> None:
        super().__init__()
        self.conv_kernel = nn.Sequential(
            nn.Conv2d(in_channels, hidden, kernel_size=kernel_size, bias=False),
            nn.BatchNorm2d(hidden),
            nn.ReLU(inplace=True),
        )
        self.conv_search = nn.Sequential(
            nn.Conv2d(in_channels, hidden, kernel_size=kernel_size, bias=False),
            nn.BatchNorm2d(hidden),
            nn.ReLU(inplace=True),
        )
        self.head = nn.Sequential(
            nn.Conv2d(hidden, hidden, kernel_size=1, bias=False),
            nn.BatchNorm2d(hidden),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, out_channels, kernel_size=1),
        )

    def forward(self, kernel: torch.Tensor, search: torch.Tensor) -> torch.Tensor:
        xcorr = xcorr_depthwise_shifted if self.export_form else xcorr_depthwise
        return self.head(xcorr(self.conv_search(search), self.conv_kernel(kernel)))


class DepthwiseRPN(nn.Module):
    """``cls`` (2 x anchors channels) and ``loc`` (4 x anchors channels) branches."""

    def __init__(self, anchor_num: int = 5, in_channels: int = 256, out_channels: int = 256) -> None:
        super().__init__()
        self.cls = DepthwiseXCorr(in_channels, out_channels, 2 * anchor_num)
        self.loc = DepthwiseXCorr(in_channels, out_channels, 4 * anchor_num)

    def forward(self, z_f: torch.Tensor, x_f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.cls(z_f, x_f), self.loc(z_f, x_f)


class MultiRPN(nn.Module):
    """One :class:`DepthwiseRPN` per level (``rpn2``, ``rpn3``...), averaged (softmax-weighted if ``weighted``).

    ``hidden`` defaults to each level's input width, as pysot; the tiny tracker narrows it.
    """

    def __init__(
        self,
        anchor_num: int,
        in_channels: Sequence[int],
        weighted: bool = False,
        hidden: Sequence[int] | None = None,
    ) -> None:
        super().__init__()
        self.weighted = weighted
        hidden = list(in_channels) if hidden is None else list(hidden)
        for i, c in enumerate(in_channels):
            self.add_module(f"rpn{i + 2}", DepthwiseRPN(anchor_num, c, hidden[i]))
        self.num = len(in_channels)
        if weighted:
            self.cls_weight = nn.Parameter(torch.ones(self.num))
            self.loc_weight = nn.Parameter(torch.ones(self.num))

    def forward(
        self, z_fs: Sequence[torch.Tensor], x_fs: Sequence[torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor]:
        if isinstance(z_fs, torch.Tensor):
            z_fs, x_fs = [z_fs], [x_fs]
        cls, loc = [], []
        for idx, (z_f, x_f) in enumerate(zip(z_fs, x_fs), start=2):
            c, lo = getattr(self, f"rpn{idx}")(z_f, x_f)
            cls.append(c)
            loc.append(lo)
        if self.weighted:
            cw = F.softmax(self.cls_weight, 0)
            lw = F.softmax(self.loc_weight, 0)
            cls_out = sum(cls[i] * cw[i] for i in range(len(cls)))
            loc_out = sum(loc[i] * lw[i] for i in range(len(loc)))
            return cls_out, loc_out
        return sum(cls) / len(cls), sum(loc) / len(loc)


def use_export_xcorr(model: nn.Module) -> nn.Module:
    """Switch every correlation in ``model`` (each module with an ``export_form`` flag: the RPN's
    :class:`DepthwiseXCorr`, the PVT++ predictors' visual encoder) to the exportable shifted form;
    returns ``model``."""
    for m in model.modules():
        if hasattr(m, "export_form"):
            m.export_form = True
    return model
