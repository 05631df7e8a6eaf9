"""A disk cache of the frozen backbone's features for visual training (``data.feature_cache``).

With the tracker's backbone frozen, the expensive part of a P_V / P_MV (or KF‡) training step is
cropping and running the backbone on the template and the k search regions of every sample. With
the search crops centred on the ground truth (``sampling.noise_crops: false``; the input noise
then stays on the motion inputs), a crop is a function of (sequence, frame, stride) alone: the
crop of frame ``f`` around the ground truth of frame ``f - stride``. The cache holds, per
sequence, the backbone output of the template crop of every frame and of the search crop of every
frame at every stride the sampler draws; training then reads them (memory-mapped ``.npy``) and
runs only the neck (trainable or not), the RPN head when its losses are on, and the predictor.

Layout: ``DIR/<key>/manifest.json`` and per sequence ``seqNNNN.z.L<level>.npy`` (T×C×h×w) and
``seqNNNN.x.L<level>.npy`` (T×S×C×H×W, zeros where ``f < stride``). The key is the sha256 of
:class:`CacheSpec` (the backbone's weights, the data config, the strides, the crop sizes, the
storage dtype and :data:`CACHE_VERSION`): another tracker checkpoint or data config gets another
folder. A sequence's files are written before the manifest lists it, so an interrupted build
resumes where it stopped.

``features: tracker-encoded`` (:class:`EncodedFeatureSource`) goes one step further for
P_V: with the neck frozen too and the predictor's first layers (``conv_kernel``, ``conv_search``,
as initialised) frozen, the cache holds their outputs (one level, c×5×5 and c×29×29) instead of the
backbone's, so a training step runs only the correlation and the layers after it. The key then
also holds :attr:`CacheSpec.encoder_sha256` (the neck's and those layers' weights).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pvtpp.train.features import TrackerFeatureSource
from pvtpp.train.sampling import Batch

__all__ = [
    "CACHE_VERSION",
    "CacheSpec",
    "CachedFeatureSource",
    "EncodedFeatureSource",
    "FeatureCache",
    "backbone_digest",
    "module_digest",
]

log = logging.getLogger(__name__)

#: bumped when what a cache file holds changes
CACHE_VERSION = 1


def module_digest(*modules: torch.nn.Module) -> str:
    """sha256 of the modules' states (names, shapes, dtypes and bytes, in order)."""
    h = hashlib.sha256()
    for module in modules:
        for name, t in module.state_dict().items():
            a = t.detach().cpu().contiguous().numpy()
            h.update(f"{name}:{a.dtype}:{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def backbone_digest(model: torch.nn.Module) -> str:
    """sha256 of the backbone's state (names, shapes, dtypes and bytes, in order)."""
    return module_digest(model.backbone)


@dataclass(frozen=True)
class CacheSpec:
    """Everything the cached arrays depend on; its sha256 names the cache folder."""

    backbone_sha256: str
    data: dict[str, Any]
    strides: tuple[int, ...]
    exemplar_size: int
    instance_size: int
    context_amount: float
    dtype: str
    version: int = CACHE_VERSION
    #: the frozen neck's and predictor encoders' weights (stage ``encoder``); empty: backbone levels
    encoder_sha256: str = ""

    def __post_init__(self) -> None:
        if self.dtype not in ("float16", "float32"):
            raise ValueError(f"feature cache dtype must be float16 or float32, got {self.dtype!r}")
        if not self.strides or min(self.strides) < 1:
            raise ValueError(f"feature cache strides must be >= 1, got {self.strides}")

    @property
    def key(self) -> str:
        body = asdict(self)
        if not self.encoder_sha256:  # the backbone stage keeps the keys it had before the field
            del body["encoder_sha256"]
        text = json.dumps(body, sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


class FeatureCache:
    """The cache folder of one :class:`CacheSpec` under ``root``: built on demand, read mem-mapped."""

    def __init__(self, root: str | Path, spec: CacheSpec) -> None:
        self.spec = spec
        self.dir = Path(root) / spec.key
        self._arrays: dict[tuple[int, str, int], np.ndarray] = {}
        self._stride_index = {s: i for i, s in enumerate(spec.strides)}

    @property
    def manifest_path(self) -> Path:
        return self.dir / "manifest.json"

    def done(self) -> int:
        """How many sequences (from the first) are complete."""
        if not self.manifest_path.exists():
            return 0
        manifest = json.loads(self.manifest_path.read_text())
        if manifest.get("key") != self.spec.key:
            raise ValueError(
                f"{self.manifest_path}: written for key {manifest.get('key')}, not {self.spec.key}"
            )
        return int(manifest["sequences_done"])

    def _file(self, sequence: int, part: str, level: int) -> Path:
        return self.dir / f"seq{sequence:04d}.{part}.L{level}.npy"

    def _write_manifest(self, done: int, levels: int) -> None:
        tmp = self.manifest_path.with_suffix(".json.tmp")
        body = {"key": self.spec.key, "sequences_done": done, "levels": levels, "spec": asdict(self.spec)}
        tmp.write_text(json.dumps(body, indent=1, default=list))
        os.replace(tmp, self.manifest_path)

    def build(self, source: TrackerFeatureSource, device: torch.device | None = None) -> None:
        """Computes the missing sequences' backbone features through ``source``'s crops."""
        device = device or torch.device("cpu")
        self.dir.mkdir(parents=True, exist_ok=True)
        dtype = np.dtype(self.spec.dtype)
        n = len(source.sequences)
        for i in range(self.done(), n):
            gt = source.sequences[i].gt_xywh
            zs: list[list[np.ndarray]] = []
            xs: list[list[np.ndarray] | None] = []
            for f in range(len(gt)):
                z = source.cached_template(
                    source.backbone(torch.from_numpy(source.template_crop(i, f)).to(device))
                )
                zs.append([lv[0].cpu().numpy() for lv in z])
                valid = [s for s in self.spec.strides if f - s >= 0]
                if not valid:  # before the smallest stride: no crop (zeros, never read)
                    xs.append(None)
                    continue
                crops = np.concatenate([source.search_crop(i, f, gt[f - s]) for s in valid])
                x = source.cached_search(source.backbone(torch.from_numpy(crops).to(device)))
                row = [np.zeros((len(self.spec.strides), *lv.shape[1:]), np.float32) for lv in x]
                for level, lv in enumerate(x):
                    for j, s in enumerate(valid):
                        row[level][self._stride_index[s]] = lv[j].cpu().numpy()
                xs.append(row)
            ref = next(r for r in xs if r is not None)
            rows = [r if r is not None else [np.zeros_like(a) for a in ref] for r in xs]
            levels = len(zs[0])
            for level in range(levels):
                self._save(self._file(i, "z", level), np.stack([z[level] for z in zs]).astype(dtype))
                self._save(self._file(i, "x", level), np.stack([r[level] for r in rows]).astype(dtype))
            self._write_manifest(i + 1, levels)
            log.info("feature cache %s: sequence %d/%d", self.dir, i + 1, n)

    @staticmethod
    def _save(path: Path, array: np.ndarray) -> None:
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as fh:
            np.save(fh, array)
        os.replace(tmp, path)

    def _array(self, sequence: int, part: str, level: int) -> np.ndarray:
        key = (sequence, part, level)
        if key not in self._arrays:
            self._arrays[key] = np.load(self._file(sequence, part, level), mmap_mode="r")
        return self._arrays[key]

    def levels(self) -> int:
        return int(json.loads(self.manifest_path.read_text())["levels"])

    def template(self, sequence: int, frame: int, level: int) -> np.ndarray:
        return self._array(sequence, "z", level)[frame]

    def search(self, sequence: int, frame: int, stride: int, level: int) -> np.ndarray:
        if stride not in self._stride_index or frame - stride < 0:
            raise KeyError(f"no cached search crop for frame {frame} at stride {stride}")
        return self._array(sequence, "x", level)[frame, self._stride_index[stride]]


class CachedFeatureSource(TrackerFeatureSource):
    """:class:`TrackerFeatureSource` whose backbone outputs come from a :class:`FeatureCache`
    (built on first use); the neck, the RPN loss and the parameter groups are the parent's."""

    def __init__(
        self,
        model: torch.nn.Module,
        sequences: Sequence[Any],
        cache_root: str | Path,
        data: dict[str, Any],
        strides: Sequence[int],
        dtype: str = "float16",
        encoder_sha256: str = "",
        **kw: Any,
    ) -> None:
        super().__init__(model, sequences, **kw)
        self.cache = FeatureCache(
            cache_root,
            CacheSpec(
                backbone_digest(model),
                data,
                tuple(int(s) for s in strides),
                self.exemplar_size,
                self.instance_size,
                self.context,
                dtype,
                encoder_sha256=encoder_sha256,
            ),
        )
        if self.cache.done() < len(self.sequences):
            log.info("building the feature cache %s (%d sequences)", self.cache.dir, len(self.sequences))
            self.cache.build(self)

    def backbone_features(
        self, batch: Batch, device: torch.device
    ) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        cache = self.cache
        zs: list[list[np.ndarray]] = [[] for _ in range(cache.levels())]
        xs: list[list[np.ndarray]] = [[] for _ in range(cache.levels())]
        for s in batch.samples:
            gt = self.sequences[s.sequence].gt_xywh
            if not np.array_equal(s.crop_boxes[:-1], gt[list(s.input_frames[:-1])]):
                raise ValueError(
                    "the feature cache holds crops centred on the ground truth: "
                    "set sampling.noise_crops=false (the input noise stays on the motions)"
                )
            for level in range(cache.levels()):
                zs[level].append(cache.template(s.sequence, s.template_frame, level))
                for cur in s.input_frames[1:]:
                    xs[level].append(cache.search(s.sequence, cur, s.stride, level))

        def tensor(rows: list[np.ndarray]) -> torch.Tensor:
            return torch.from_numpy(np.stack(rows).astype(np.float32)).to(device)

        return [tensor(r) for r in zs], [tensor(r) for r in xs]


class EncodedFeatureSource(CachedFeatureSource):
    """P_V training with the neck and the predictor's first layers frozen: the cache holds
    ``net.encode``'s outputs and :meth:`features` returns them (``encoded``: the actor then calls
    ``net.forward_encoded``). The encoders are used in eval mode (their BatchNorm statistics as at
    run time) and get no gradient; ``net`` is the network being trained, as initialised."""

    encoded = True

    def __init__(
        self, model: torch.nn.Module, sequences: Sequence[Any], net: torch.nn.Module, **kw: Any
    ) -> None:
        if kw.get("train_neck", True) or kw.get("rpn_weights") is not None:
            raise ValueError(
                "features=tracker-encoded needs the tracker frozen: optim.neck_lr 0, no RPN losses"
            )
        self.net = net
        for module in (net.conv_kernel, net.conv_search):
            for p in module.parameters():
                p.requires_grad_(False)
        super().__init__(
            model, sequences, encoder_sha256=module_digest(model.neck, net.conv_kernel, net.conv_search), **kw
        )

    def _encode(self, levels: list[torch.Tensor], layer: torch.nn.Module) -> list[torch.Tensor]:
        modes = [m.training for m in (self.model.neck, layer)]
        self.model.neck.eval()
        layer.eval()
        with torch.no_grad():
            out = [layer(self._neck(levels)[-1])]
        self.model.neck.train(modes[0])
        layer.train(modes[1])
        return out

    def cached_template(self, levels: list[torch.Tensor]) -> list[torch.Tensor]:
        return self._encode(levels, self.net.conv_kernel)

    def cached_search(self, levels: list[torch.Tensor]) -> list[torch.Tensor]:
        return self._encode(levels, self.net.conv_search)

    def features(self, batch: Batch, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        zs, xs = self.backbone_features(batch, device)
        b = len(batch.samples)
        return zs[0], xs[0].reshape(b, xs[0].shape[0] // b, *xs[0].shape[1:])
