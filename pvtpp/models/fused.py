"""A fused float32 NumPy evaluation of a trained ``P_M`` (inference only).

At batch 1 the motion predictor is a few thousand multiply-accumulates, so torch's per-operator
dispatch (about a dozen modules) costs far more than the arithmetic. :class:`FusedMotionNet` is the
same eval-mode function of the same weights with the overhead removed:

* every eval-mode BatchNorm is folded into the layer before it (``W' = W·γ/σ``,
  ``b' = (b − μ)·γ/σ + β``);
* the ``Conv1d(h1, h1, 3, pad 1)`` over the k steps is one matrix product of the zero-padded,
  unrolled input (k × 3·h1) with the unrolled kernel;
* the N per-offset heads are one (N·h3 × h2) product, followed by the shared LayerNorm, ReLU and
  output layer applied to all N rows at once.

The ``nn.Module`` stays the source of truth (training, checkpoints, official equality): a
:class:`FusedMotionNet` is derived from it with :meth:`FusedMotionNet.from_module`, and
:meth:`FusedMotionNet.matches` tells whether the module has changed since (another module, or any
parameter or buffer modified in place, e.g. by an optimiser step or ``load_state_dict``).
Evaluation is in float32 like the module's; results equal the module's to float32 rounding.
:meth:`FusedMotionNet.arrays` / :meth:`FusedMotionNet.from_arrays` round-trip the folded weights
through plain arrays (the ``.npz`` that :mod:`pvtpp.predictors.loading` ships beside a checkpoint), so
a fused net can be rebuilt, bit for bit, without torch.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["FusedMotionNet"]

F32 = np.float32

#: the folded weights, all that :meth:`FusedMotionNet.__call__` reads
ARRAY_NAMES = (
    "enc_w",
    "enc_b",
    "enc_ln_w",
    "enc_ln_b",
    "enc_eps",
    "mean_h1",
    "conv_w",
    "conv_b",
    "mean_k",
    "mid_w",
    "mid_b",
    "head_w",
    "head_b",
    "dec_ln_w",
    "dec_ln_b",
    "dec_eps",
    "mean_h3",
    "dec_w",
    "dec_b",
)


def _np(t: Any) -> np.ndarray:
    return t.detach().cpu().double().numpy()


def _fold_bn(weight: np.ndarray, bias: np.ndarray, bn: Any) -> tuple[np.ndarray, np.ndarray]:
    """Fold an eval-mode BatchNorm into the preceding layer (output channels on axis 0)."""
    scale = _np(bn.weight) / np.sqrt(_np(bn.running_var) + bn.eps)
    shape = (-1,) + (1,) * (weight.ndim - 1)
    return weight * scale.reshape(shape), (bias - _np(bn.running_mean)) * scale + _np(bn.bias)


def _centring(n: int) -> np.ndarray:
    """``x @ C`` subtracts the mean of the last axis (LayerNorm's centring, folded into a layer)."""
    return np.eye(n) - np.full((n, n), 1.0 / n)


class FusedMotionNet:
    """Eval-mode ``MotionPredictorNet`` as float32 NumPy: ``(B×)k×8 -> (B×)N×4``."""

    def __init__(self, module: Any) -> None:
        enc_lin, enc_ln = module.input_encode[0], module.input_encode[1]
        conv, conv_bn = module.temporal[0], module.temporal[1]
        mid_lin, mid_bn = module.mid_hidden[0], module.mid_hidden[1]
        dec_ln, dec_lin = module.out_decode[0], module.out_decode[2]
        if conv.kernel_size != (3,) or conv.padding != (1,) or conv.stride != (1,) or conv.dilation != (1,):
            raise ValueError("FusedMotionNet: expects the temporal Conv1d(h1, h1, 3, padding=1)")
        self.k = int(module.num_input)
        self.num_output = int(module.num_output)
        self._module = module
        self._tensors = [*module.parameters(), *module.buffers()]
        self._versions = self._version_sum()
        # input encoder: Linear then LayerNorm; the LayerNorm's centring is folded into the Linear
        h1 = enc_lin.out_features
        c1 = _centring(h1)
        self.enc_w = (_np(enc_lin.weight).T @ c1).astype(F32)  # 8 × h1, output already centred
        self.enc_b = (_np(enc_lin.bias) @ c1).astype(F32)
        self.enc_ln_w, self.enc_ln_b = _np(enc_ln.weight).astype(F32), _np(enc_ln.bias).astype(F32)
        self.enc_eps = F32(enc_ln.eps)
        self.mean_h1 = np.full((h1, 1), 1.0 / h1, dtype=F32)
        # temporal conv (+ folded BN): one product with the three taps side by side; tap j of
        # output step t reads input step t + j - 1 (zero outside)
        w, b = _fold_bn(_np(conv.weight), _np(conv.bias), conv_bn)  # h1 × h1 × 3
        self.h1 = h1
        self.conv_w = np.concatenate([w[:, :, j].T for j in range(3)], axis=1).astype(F32)  # h1 × 3·h1
        self.conv_b = b.astype(F32)
        self.mean_k = np.full((1, self.k), 1.0 / self.k, dtype=F32)
        w, b = _fold_bn(_np(mid_lin.weight), _np(mid_lin.bias), mid_bn)
        self.mid_w = w.T.astype(F32)  # h1 × h2
        self.mid_b = b.astype(F32)
        # N heads as one product, each head's output centred for the shared decoder LayerNorm
        heads = module.pred_head
        self.h3 = h3 = int(heads[0].weight.shape[0])
        c3 = _centring(h3)
        self.head_w = np.concatenate([_np(h.weight).T @ c3 for h in heads], axis=1).astype(F32)  # h2 × N·h3
        self.head_b = np.concatenate([_np(h.bias) @ c3 for h in heads]).astype(F32)
        self.dec_ln_w, self.dec_ln_b = _np(dec_ln.weight).astype(F32), _np(dec_ln.bias).astype(F32)
        self.dec_eps = F32(dec_ln.eps)
        self.mean_h3 = np.full((h3, 1), 1.0 / h3, dtype=F32)
        self.dec_w = _np(dec_lin.weight).T.astype(F32)  # h3 × 4
        self.dec_b = _np(dec_lin.bias).astype(F32)

    @classmethod
    def from_module(cls, module: Any) -> FusedMotionNet:
        return cls(module)

    def arrays(self) -> dict[str, np.ndarray]:
        """The folded weights and the sizes (``k``, ``num_output``, ``h1``, ``h3``) as arrays."""
        out = {name: np.asarray(getattr(self, name)) for name in ARRAY_NAMES}
        out.update({n: np.asarray(getattr(self, n), dtype=np.int64) for n in ("k", "num_output", "h1", "h3")})
        return out

    @classmethod
    def from_arrays(cls, arrays: Any) -> FusedMotionNet:
        """A fused net from :meth:`arrays` (a mapping or an open ``.npz``); it matches no module."""
        net = cls.__new__(cls)
        for name in ARRAY_NAMES:
            value = np.asarray(arrays[name])
            if value.dtype != F32:
                raise ValueError(f"{name}: expected float32 weights, got {value.dtype}")
            setattr(net, name, value if value.ndim else F32(value))
        for name in ("k", "num_output", "h1", "h3"):
            setattr(net, name, int(arrays[name]))
        net._module = None
        net._tensors = []
        net._versions = 0
        return net

    def _version_sum(self) -> int:
        # a tensor's _version grows with every in-place change (optimiser step, load_state_dict)
        return sum(t._version for t in self._tensors)

    def matches(self, module: Any) -> bool:
        """Whether this evaluation is still that of ``module``: the same module object, and none of
        its parameters or buffers modified in place since. (A parameter *replaced* by assignment
        is not seen: re-derive with :meth:`from_module` after such surgery.)"""
        return self._module is not None and module is self._module and self._version_sum() == self._versions

    def __call__(self, motion: np.ndarray) -> np.ndarray:
        x = np.asarray(motion, dtype=F32)
        if x.shape[-2:] != (self.k, 8) or x.ndim not in (2, 3):
            raise ValueError(f"motion: expected (B×){self.k}×8, got shape {np.shape(motion)}")
        zero = F32(0)
        # Linear + LayerNorm + ReLU per step (centred by the folded weights)
        z = x @ self.enc_w + self.enc_b
        h = np.maximum(
            z / np.sqrt((z * z) @ self.mean_h1 + self.enc_eps) * self.enc_ln_w + self.enc_ln_b, zero
        )
        # Conv1d(3, pad 1) + BN + ReLU over the k steps, then the mean over time
        y = h @ self.conv_w
        h1 = self.h1
        c = y[..., h1 : 2 * h1] + self.conv_b
        c[..., 1:, :] += y[..., :-1, :h1]
        c[..., :-1, :] += y[..., 1:, 2 * h1 :]
        t = self.mean_k @ np.maximum(c, zero)  # (B×)1×h1
        cue = np.maximum(t @ self.mid_w + self.mid_b, zero)
        # N heads, the shared LayerNorm + ReLU + Linear on every head's row
        z = (cue @ self.head_w + self.head_b).reshape(*x.shape[:-2], self.num_output, self.h3)
        d = np.maximum(
            z / np.sqrt((z * z) @ self.mean_h3 + self.dec_eps) * self.dec_ln_w + self.dec_ln_b, zero
        )
        return d @ self.dec_w + self.dec_b
