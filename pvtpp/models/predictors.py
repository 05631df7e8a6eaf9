"""PVT++ predictor networks: motion ``P_M``, visual ``P_V`` and joint ``P_MV`` (late fusion).

Pure modules: tensors in, raw network outputs out. The relative motion factor (multiplying the
outputs by the mean absolute per-frame motion), the schedule and the box conversion live in
:mod:`pvtpp.predictors.learned`, not here.

Attribute names, layer order and tensor shapes follow the official release (``LB_v5``,
``LBv_v5``, ``MV_v16``), so an official ``state_dict`` loads key for key:

* motion: per-step ``Linear(8, h1) + LayerNorm + ReLU`` → ``Conv1d(h1, h1, 3, pad 1) + BN + ReLU``
  over time → mean over time → ``Linear(h1, h2) + BN + ReLU`` → N heads ``Linear(h2, h3)`` →
  shared ``LayerNorm + ReLU + Linear(h3, 4)``;
* visual: ``Conv2d(C, c, 3)`` + BN + ReLU on template and on each search feature → depth-wise
  cross-correlation → ``1x1 conv + BN + ReLU`` → ``Conv3d(c, c, 3, pad 1) + BN + ReLU`` over
  (time, H, W) → mean → the same decoder; an auxiliary localisation branch (``1x1 conv + BN +
  ReLU + 1x1 conv to 4``, spatial mean) used only in training;
* joint: both encoders, and three decoders (motion, visual, concat(visual, motion)); only the joint
  one is used at inference, the other two are auxiliary in training.

An unused ``head`` module sits next to the per-offset heads (the official code clones it), so it
is kept for checkpoint compatibility.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from pvtpp.models.rpn import xcorr_depthwise, xcorr_depthwise_shifted

__all__ = [
    "JointPredictorNet",
    "MotionPredictorNet",
    "VisualPredictorNet",
    "count_macs",
    "joint_from_motion",
    "xcorr_depthwise",
]

#: while count_macs runs, the batched head product adds its MACs here
_MAC_COUNT: list[int] = []

MOTION_INPUT_DIM = 8  # [dx/w, dy/h, log w ratio, log h ratio] and the same divided by the frame gap


def _decoder(hidden_3: int) -> nn.Sequential:
    return nn.Sequential(nn.LayerNorm(hidden_3), nn.ReLU(), nn.Linear(hidden_3, 4))


def _mid(in_dim: int, hidden_2: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, hidden_2), nn.BatchNorm1d(hidden_2), nn.ReLU())


def _clones(module: nn.Module, n: int) -> nn.ModuleList:
    return nn.ModuleList(copy.deepcopy(module) for _ in range(n))


def _input_encoder(hidden_1: int) -> nn.Sequential:
    """Per-step motion encoding (P_M ``input_encode``; P_MV's motion branch)."""
    return nn.Sequential(nn.Linear(MOTION_INPUT_DIM, hidden_1), nn.LayerNorm(hidden_1), nn.ReLU())


def _temporal_1d(hidden_1: int) -> nn.Sequential:
    """Motion interaction over time (P_M ``temporal``, P_MV ``interact_m``)."""
    return nn.Sequential(nn.Conv1d(hidden_1, hidden_1, 3, padding=1), nn.BatchNorm1d(hidden_1), nn.ReLU())


def _visual_encoder(in_ch: int, hid: int, k: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(in_ch, hid, kernel_size=k, bias=False), nn.BatchNorm2d(hid), nn.ReLU())


def _pointwise(hid: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(hid, hid, kernel_size=1, bias=False), nn.BatchNorm2d(hid), nn.ReLU())


def _loc_head(hid: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(hid, hid, kernel_size=1, bias=False),
        nn.BatchNorm2d(hid),
        nn.ReLU(),
        nn.Conv2d(hid, 4, kernel_size=1),
    )


def _init_weights(root: nn.Module, zero_conv1d_bias: bool) -> None:
    """Kaiming-normal (fan-out, ReLU) on every linear and conv layer, zero linear biases."""
    for m in root.modules():
        if isinstance(m, nn.Linear):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            nn.init.zeros_(m.bias)
        elif isinstance(m, (nn.Conv1d, nn.Conv2d, nn.Conv3d)):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            if isinstance(m, nn.Conv1d) and zero_conv1d_bias and m.bias is not None:
                nn.init.zeros_(m.bias)


def _decode(cue: torch.Tensor, heads: nn.ModuleList, decoder: nn.Sequential) -> torch.Tensor:
    """B×h2 cue -> B×N×4: one linear head per future offset (applied as one batched product),
    then the shared decoder."""
    weight = torch.stack([h.weight for h in heads])  # N×h3×h2
    bias = torch.stack([h.bias for h in heads])  # N×h3
    if _MAC_COUNT:
        _MAC_COUNT[-1] += cue.shape[0] * weight.numel()
    return decoder(torch.einsum("bi,noi->bno", cue, weight) + bias)


def _heads(state: dict, prefix: str) -> int:
    """How many per-offset heads ``prefix.<i>.weight`` a state dict holds."""
    return len({k.split(".")[1] for k in state if k.startswith(prefix + ".") and k.endswith(".weight")})


def _dim(state: dict, key: str, dim: int) -> int:
    """A tensor's size along ``dim``; KeyError naming ``key`` when the state lacks it."""
    if key not in state:
        raise KeyError(key)
    return int(state[key].shape[dim])


def _check(name: str, x: torch.Tensor, dims: int) -> None:
    if x.dim() != dims:
        raise ValueError(f"{name}: expected a {dims}-D tensor, got shape {tuple(x.shape)}")


class MotionPredictorNet(nn.Module):
    """``P_M``: ``forward(motion: B×k×8) -> B×N×4`` raw motion factors for offsets 1…N."""

    def __init__(
        self,
        hidden_1: int = 64,
        hidden_2: int = 32,
        hidden_3: int = 32,
        num_input: int = 3,
        num_output: int = 3,
    ) -> None:
        super().__init__()
        self.num_input = num_input
        self.num_output = num_output
        self.input_encode = _input_encoder(hidden_1)
        self.temporal = _temporal_1d(hidden_1)
        self.mid_hidden = _mid(hidden_1, hidden_2)
        self.head = nn.Linear(hidden_2, hidden_3)
        self.pred_head = _clones(self.head, num_output)
        self.out_decode = _decoder(hidden_3)
        _init_weights(self, zero_conv1d_bias=True)

    @classmethod
    def sizes_from_state(cls, state: dict) -> dict[str, int]:
        """The constructor arguments that fit an (official or project) ``state_dict``."""
        return {
            "hidden_1": _dim(state, "input_encode.0.weight", 0),
            "hidden_2": _dim(state, "mid_hidden.0.weight", 0),
            "hidden_3": _dim(state, "head.weight", 0),
            "num_output": _heads(state, "pred_head"),
        }

    def forward(self, motion: torch.Tensor) -> torch.Tensor:
        _check("motion", motion, 3)
        x = self.input_encode(motion)  # B×k×h1
        cue = self.temporal(x.transpose(1, 2)).mean(dim=2)  # B×h1
        return _decode(self.mid_hidden(cue), self.pred_head, self.out_decode)


def _interact_3d(hid: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv3d(hid, hid, (3, 3, 3), padding=(1, 1, 1)), nn.BatchNorm3d(hid), nn.ReLU())


class _VisualEncoder(nn.Module):
    """Shared by P_V and P_MV: depth-wise correlation of template and search features.

    Builds the official first modules of both layouts (``conv_kernel``, ``conv_search``,
    ``hidden_conv``, in that order); the subclass adds its own, then ``pred_loc_head``.
    """

    pred_loc_head: nn.Sequential
    #: the correlation in its exportable shifted-sum form (:func:`pvtpp.models.rpn.use_export_xcorr`
    #: sets it on a copy about to be exported); the grouped-conv form otherwise
    export_form: bool = False

    def __init__(
        self, dwconv_k: int, dwconv_id: int, dwconv_hd: int, num_input: int, num_output: int
    ) -> None:
        super().__init__()
        self.num_input = num_input
        self.num_output = num_output
        self.conv_kernel = _visual_encoder(dwconv_id, dwconv_hd, dwconv_k)
        self.conv_search = _visual_encoder(dwconv_id, dwconv_hd, dwconv_k)
        self.hidden_conv = _pointwise(dwconv_hd)

    @staticmethod
    def _visual_sizes(state: dict, heads: str) -> dict[str, int]:
        return {
            "dwconv_k": _dim(state, "conv_kernel.0.weight", 2),
            "dwconv_id": _dim(state, "conv_kernel.0.weight", 1),
            "dwconv_hd": _dim(state, "conv_kernel.0.weight", 0),
            "hidden_2": _dim(state, "mid_hidden_v.0.weight", 0),
            "hidden_3": _dim(state, "head.weight", 0),
            "num_output": _heads(state, heads),
        }

    def encode(self, template: torch.Tensor, search: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The first layers alone (``conv_kernel`` on the template, ``conv_search`` on each search
        feature): template B×C×7×7, search B×k×C×31×31 -> (B×c×5×5, B×k×c×29×29). Training with
        these layers frozen caches their outputs (``features: tracker-encoded``) and runs
        the rest, :meth:`similarity_encoded`."""
        _check("template", template, 4)
        _check("search", search, 5)
        b, k = search.shape[:2]
        srch = self.conv_search(search.reshape(b * k, *search.shape[2:]))
        return self.conv_kernel(template), srch.reshape(b, k, *srch.shape[1:])

    def similarity_encoded(self, kern: torch.Tensor, srch: torch.Tensor) -> torch.Tensor:
        """The correlation of :meth:`encode`'s outputs (B×c×5×5, B×k×c×29×29) -> B×c×k×25×25."""
        b, k = srch.shape[:2]
        kern = kern.unsqueeze(1).expand(-1, k, -1, -1, -1).reshape(b * k, *kern.shape[1:])
        xcorr = xcorr_depthwise_shifted if self.export_form else xcorr_depthwise
        sim = self.hidden_conv(xcorr(srch.reshape(b * k, *srch.shape[2:]), kern))
        return sim.reshape(b, k, *sim.shape[1:]).transpose(1, 2)

    def similarity(self, template: torch.Tensor, search: torch.Tensor) -> torch.Tensor:
        """template B×C×7×7, search B×k×C×31×31 -> B×c×k×25×25 (channels, time, H, W)."""
        return self.similarity_encoded(*self.encode(template, search))

    def auxiliary_encoded(self, kern: torch.Tensor, srch: torch.Tensor) -> torch.Tensor:
        """:meth:`auxiliary` from :meth:`encode`'s outputs (B×c×5×5, one search B×c×29×29)."""
        xcorr = xcorr_depthwise_shifted if self.export_form else xcorr_depthwise
        return self.pred_loc_head(xcorr(srch, kern)).mean(dim=(2, 3))

    def auxiliary(self, template: torch.Tensor, search: torch.Tensor) -> torch.Tensor:
        """Auxiliary localisation branch (training only): template B×C×7×7, one search B×C×31×31
        -> B×4 estimate of the current frame's motion."""
        _check("template", template, 4)
        _check("search", search, 4)
        return self.auxiliary_encoded(self.conv_kernel(template), self.conv_search(search))


class VisualPredictorNet(_VisualEncoder):
    """``P_V``: ``forward(template B×C×7×7, search B×k×C×31×31) -> B×N×4``."""

    def __init__(
        self,
        dwconv_k: int = 3,
        dwconv_id: int = 256,
        dwconv_hd: int = 64,
        hidden_2: int = 32,
        hidden_3: int = 32,
        num_input: int = 3,
        num_output: int = 3,
    ) -> None:
        super().__init__(dwconv_k, dwconv_id, dwconv_hd, num_input, num_output)
        self.interact = _interact_3d(dwconv_hd)
        self.mid_hidden_v = _mid(dwconv_hd, hidden_2)
        self.head = nn.Linear(hidden_2, hidden_3)
        self.pred_head_v = _clones(self.head, num_output)
        self.out_decode_v = _decoder(hidden_3)
        self.pred_loc_head = _loc_head(dwconv_hd)
        _init_weights(self, zero_conv1d_bias=False)

    @classmethod
    def sizes_from_state(cls, state: dict) -> dict[str, int]:
        """The constructor arguments that fit an (official or project) ``state_dict``."""
        return cls._visual_sizes(state, "pred_head_v")

    def forward(self, template: torch.Tensor, search: torch.Tensor) -> torch.Tensor:
        return self.forward_encoded(*self.encode(template, search))

    def forward_encoded(self, kern: torch.Tensor, srch: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` from :meth:`encode`'s outputs."""
        cue = self.interact(self.similarity_encoded(kern, srch)).mean(dim=(2, 3, 4))
        return _decode(self.mid_hidden_v(cue), self.pred_head_v, self.out_decode_v)


class JointPredictorNet(_VisualEncoder):
    """``P_MV``: ``forward(motion B×k×8, template B×C×7×7, search B×k×C×31×31) -> B×N×4``.

    :meth:`forward_all` also returns the motion-only and visual-only decoders' outputs (auxiliary
    in training).
    """

    def __init__(
        self,
        dwconv_k: int = 3,
        dwconv_id: int = 256,
        dwconv_hd: int = 64,
        hidden_1: int = 64,
        hidden_2: int = 32,
        hidden_3: int = 32,
        num_input: int = 3,
        num_output: int = 3,
    ) -> None:
        super().__init__(dwconv_k, dwconv_id, dwconv_hd, num_input, num_output)
        self.input_encode = _input_encoder(hidden_1)
        self.interact_m = _temporal_1d(hidden_1)
        self.interact_v = _interact_3d(dwconv_hd)
        self.mid_hidden_m = _mid(hidden_1, hidden_2)
        self.mid_hidden_v = _mid(dwconv_hd, hidden_2)
        self.mid_hidden_mv = _mid(hidden_1 + dwconv_hd, hidden_2)
        self.head = nn.Linear(hidden_2, hidden_3)
        self.pred_head_v = _clones(self.head, num_output)
        self.pred_head_m = _clones(self.head, num_output)
        self.pred_head_mv = _clones(self.head, num_output)
        self.out_decode_v = _decoder(hidden_3)
        self.out_decode_m = _decoder(hidden_3)
        self.out_decode_mv = _decoder(hidden_3)
        self.pred_loc_head = _loc_head(dwconv_hd)
        _init_weights(self, zero_conv1d_bias=False)

    @classmethod
    def sizes_from_state(cls, state: dict) -> dict[str, int]:
        """The constructor arguments that fit an (official or project) ``state_dict``."""
        return {
            **cls._visual_sizes(state, "pred_head_v"),
            "hidden_1": _dim(state, "input_encode.0.weight", 0),
        }

    def _cues(
        self, motion: torch.Tensor, kern: torch.Tensor, srch: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        _check("motion", motion, 3)
        visual = self.interact_v(self.similarity_encoded(kern, srch)).mean(dim=(2, 3, 4))
        moving = self.interact_m(self.input_encode(motion).transpose(1, 2)).mean(dim=2)
        return visual, moving

    def forward(self, motion: torch.Tensor, template: torch.Tensor, search: torch.Tensor) -> torch.Tensor:
        visual, moving = self._cues(motion, *self.encode(template, search))
        return _decode(
            self.mid_hidden_mv(torch.cat([visual, moving], dim=1)), self.pred_head_mv, self.out_decode_mv
        )

    def forward_all(
        self, motion: torch.Tensor, template: torch.Tensor, search: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(motion decoder, visual decoder, joint decoder) outputs, each B×N×4."""
        return self.forward_all_encoded(motion, *self.encode(template, search))

    def forward_all_encoded(
        self, motion: torch.Tensor, kern: torch.Tensor, srch: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`forward_all` from :meth:`encode`'s outputs."""
        visual, moving = self._cues(motion, kern, srch)
        out_m = _decode(self.mid_hidden_m(moving), self.pred_head_m, self.out_decode_m)
        out_v = _decode(self.mid_hidden_v(visual), self.pred_head_v, self.out_decode_v)
        joint = self.mid_hidden_mv(torch.cat([visual, moving], dim=1))
        return out_m, out_v, _decode(joint, self.pred_head_mv, self.out_decode_mv)


def count_macs(module: nn.Module, *inputs: torch.Tensor) -> int:
    """Multiply-accumulates of one forward pass, counted from the linear and conv layers' shapes."""
    total = 0

    def hook(m: nn.Module, args: tuple, out: torch.Tensor) -> None:
        nonlocal total
        if isinstance(m, nn.Linear):
            total += out.numel() * m.in_features
        elif isinstance(m, (nn.Conv1d, nn.Conv2d, nn.Conv3d)):
            k = 1
            for s in m.kernel_size:
                k *= s
            total += out.numel() * (m.in_channels // m.groups) * k

    heads = {id(h) for m in module.modules() if isinstance(m, nn.ModuleList) for h in m}
    handles = [
        m.register_forward_hook(hook)
        for m in module.modules()
        if not list(m.children()) and id(m) not in heads
    ]
    _MAC_COUNT.append(0)
    try:
        with torch.no_grad():
            module(*inputs)
    finally:
        for h in handles:
            h.remove()
        total += _MAC_COUNT.pop()
    # the depth-wise correlation is a functional conv: count it separately
    if isinstance(module, _VisualEncoder) and len(inputs) >= 2:
        search = inputs[-1]
        b, k = search.shape[:2]
        hid = module.conv_search[0].out_channels
        ks = module.conv_kernel[0].kernel_size[0]
        t_out = inputs[-2].shape[-1] - ks + 1
        s_out = search.shape[-1] - ks + 1
        total += b * k * hid * (s_out - t_out + 1) ** 2 * t_out * t_out
    return total


def joint_from_motion(motion: MotionPredictorNet, joint: JointPredictorNet) -> JointPredictorNet:
    """Warm-start ``joint`` from a trained ``motion`` network (in place; returns ``joint``).

    The motion encoder and the motion decoder get P_M's weights; the joint decoder gets P_M's
    decoder with zero weights on the visual half of its fusion layer, so the joint output equals
    P_M's output until joint training teaches it to use the visual cue.
    """
    m, j = motion, joint
    pairs = [
        (m.input_encode, j.input_encode),
        (m.temporal, j.interact_m),
        (m.mid_hidden, j.mid_hidden_m),
        (m.pred_head, j.pred_head_m),
        (m.out_decode, j.out_decode_m),
        (m.pred_head, j.pred_head_mv),
        (m.out_decode, j.out_decode_mv),
    ]
    with torch.no_grad():
        for src, dst in pairs:
            dst.load_state_dict(src.state_dict())
        fuse = j.mid_hidden_mv
        visual = fuse[0].in_features - m.mid_hidden[0].in_features
        fuse[0].weight.zero_()
        fuse[0].weight[:, visual:] = m.mid_hidden[0].weight
        fuse[0].bias.copy_(m.mid_hidden[0].bias)
        fuse[1].load_state_dict(m.mid_hidden[1].state_dict())
    return j
