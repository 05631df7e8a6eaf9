"""SiamRPN++ as two ONNX graphs, and the tracker that runs them with ONNX Runtime (no torch).

:func:`export_siamrpn` writes, into one folder, ``template.onnx`` (exemplar crop 1 x 3 x 127 x 127
-> the neck's template levels), ``search.onnx`` (search crop 1 x 3 x H x W with H, W dynamic, and
the template levels -> ``cls``, ``loc`` and the last search level) and ``manifest.json`` (the
network's :class:`~pvtpp.models.siamrpn_config.SiamRPNConfig`, the source checkpoint's sha256,
the graphs' input and output names). The correlation is exported in its shifted-sum form
(:func:`pvtpp.models.rpn.use_export_xcorr`), the template levels being a graph input.

:class:`OnnxSiamRPNTracker` is :class:`~pvtpp.trackers.siamrpn.SiamRPNTracker` (the same crops,
penalties and box update) over :class:`OnnxSiamRPNNet`. Registered as ``siamrpn-tiny-onnx-v1``: the
shipped export of the default tracker, ``weights/siamrpn_tiny_onnx/`` (``checkpoint=`` another
export folder). ``tracking.tracker_config`` takes :class:`OnnxRuntimeConfig` (execution providers
in order of preference, intra-op threads).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from pvtpp.fieldchecks import require_positive
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.trackers.siamrpn import SiamRPNNetwork, SiamRPNTracker

__all__ = [
    "DEFAULT_TINY_EXPORT",
    "MANIFEST_NAME",
    "OnnxExportError",
    "OnnxRuntimeConfig",
    "OnnxSiamRPNNet",
    "OnnxSiamRPNTracker",
    "export_siamrpn",
    "read_manifest",
    "sha256_file",
]

log = logging.getLogger(__name__)

MANIFEST_NAME = "manifest.json"
#: what ``manifest.json``'s ``format`` says; ``version`` changes when the graphs' interface does
MANIFEST_FORMAT = "pvtpp-siamrpn-onnx"
MANIFEST_VERSION = 1
OPSET = 17
#: the shipped export of the default tracker (``pvtpp tracker export siamrpn-tiny-v1 --out ...``)
DEFAULT_TINY_EXPORT = Path(__file__).resolve().parent / "weights" / "siamrpn_tiny_onnx"


class OnnxExportError(ValueError):
    """An export folder that cannot be used (missing file, wrong manifest); the message names it."""


@dataclass(frozen=True)
class OnnxRuntimeConfig:
    """How ONNX Runtime runs the graphs (``tracking.tracker_config`` of an ONNX tracker)."""

    #: execution providers in order of preference; those this onnxruntime lacks are skipped
    #: (``CUDAExecutionProvider``, ``TensorrtExecutionProvider`` on a Jetson build)
    providers: list[str] = field(default_factory=lambda: ["CPUExecutionProvider"])
    #: intra-op threads (1: the default tracker is small, threads cost more than they gain on a busy CPU)
    threads: int = 1

    def __post_init__(self) -> None:
        if not self.providers or not all(isinstance(p, str) and p for p in self.providers):
            raise ValueError(
                f"providers: expected a non-empty list of provider names, got {self.providers!r}"
            )
        if not isinstance(self.threads, int) or isinstance(self.threads, bool):
            raise ValueError(f"threads: expected an integer, got {self.threads!r}")
        require_positive(self, "threads")


def sha256_file(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# ----- export (needs torch) ------------------------------------------------------------------------
def _graph_modules(model: Any) -> tuple[Any, Any]:
    from torch import nn

    class Template(nn.Module):
        def __init__(self, m: Any) -> None:
            super().__init__()
            self.m = m

        def forward(self, z: Any) -> tuple[Any, ...]:
            return tuple(self.m._as_list(self.m.neck(self.m.backbone(z))))

    class Search(nn.Module):
        def __init__(self, m: Any) -> None:
            super().__init__()
            self.m = m

        def forward(self, x: Any, *zf: Any) -> tuple[Any, Any, Any]:
            xf = self.m._as_list(self.m.neck(self.m.backbone(x)))
            cls, loc = self.m.rpn_head(list(zf), xf)
            return cls, loc, xf[-1]

    return Template(model).eval(), Search(model).eval()


def export_siamrpn(model: Any, out_dir: str | Path, tracker_id: str, checkpoint: str | Path | None) -> Path:
    """Write ``model`` (a :class:`pvtpp.models.siamrpn.SiamRPN`) as ONNX graphs and a manifest
    into ``out_dir``; returns the manifest's path. ``model`` itself is not changed."""
    import copy
    import warnings

    import torch

    from pvtpp.models.rpn import use_export_xcorr

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    net = use_export_xcorr(copy.deepcopy(model)).eval()
    template, search = _graph_modules(net)
    t = net.config.track
    z = torch.full((1, 3, t.exemplar_size, t.exemplar_size), 114.0)
    x = torch.full((1, 3, t.instance_size, t.instance_size), 114.0)
    with torch.no_grad():
        zf = template(z)
    zf_names = [f"zf{i}" for i in range(len(zf))]
    with warnings.catch_warnings():
        # the TorchScript exporter (exact for this static graph, and fast) warns that it is legacy
        warnings.simplefilter("ignore")
        torch.onnx.export(
            template,
            (z,),
            str(out / "template.onnx"),
            dynamo=False,
            opset_version=OPSET,
            input_names=["z"],
            output_names=zf_names,
        )
        torch.onnx.export(
            search,
            (x, *zf),
            str(out / "search.onnx"),
            dynamo=False,
            opset_version=OPSET,
            input_names=["x", *zf_names],
            output_names=["cls", "loc", "xf"],
            dynamic_axes={
                "x": {2: "height", 3: "width"},
                "cls": {2: "score_h", 3: "score_w"},
                "loc": {2: "score_h", 3: "score_w"},
                "xf": {2: "feature_h", 3: "feature_w"},
            },
        )
    manifest = {
        "format": MANIFEST_FORMAT,
        "version": MANIFEST_VERSION,
        "tracker": tracker_id,
        "checkpoint": None if checkpoint is None else Path(checkpoint).name,
        "checkpoint_sha256": None if checkpoint is None else sha256_file(checkpoint),
        "opset": OPSET,
        "template": "template.onnx",
        "search": "search.onnx",
        "template_levels": zf_names,
        "config": dataclasses.asdict(net.config),
    }
    path = out / MANIFEST_NAME
    path.write_text(json.dumps(manifest, indent=2) + "\n")
    return path


# ----- runtime (onnxruntime and numpy only) --------------------------------------------------------
def read_manifest(export_dir: str | Path) -> dict[str, Any]:
    """The manifest of an export folder, checked (format, version, both graph files present)."""
    d = Path(export_dir)
    path = d / MANIFEST_NAME
    if not path.is_file():
        raise OnnxExportError(
            f"{d}: not an ONNX export folder (no {MANIFEST_NAME}; write one with `pvtpp tracker export`)"
        )
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise OnnxExportError(f"{path}: cannot be read as JSON: {exc}") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise OnnxExportError(f"{path}: format is not {MANIFEST_FORMAT!r}")
    if manifest.get("version") != MANIFEST_VERSION:
        raise OnnxExportError(
            f"{path}: version {manifest.get('version')!r}, this build reads {MANIFEST_VERSION} (export again)"
        )
    for key in ("template", "search"):
        if not (d / str(manifest.get(key))).is_file():
            raise OnnxExportError(f"{path}: its {key} graph {manifest.get(key)!r} is missing")
    return manifest


def _session(path: Path, runtime: OnnxRuntimeConfig) -> Any:
    import onnxruntime as ort

    available = set(ort.get_available_providers())
    providers = [p for p in runtime.providers if p in available]
    if not providers:
        raise OnnxExportError(
            f"none of the providers {runtime.providers} is available in this onnxruntime "
            f"(it has {sorted(available)})"
        )
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = runtime.threads
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), sess_options=opts, providers=providers)


class OnnxSiamRPNNet(SiamRPNNetwork):
    """The exported template and search graphs of one export folder, run by ONNX Runtime."""

    def __init__(self, export_dir: str | Path, runtime: OnnxRuntimeConfig | None = None) -> None:
        from pvtpp.config import ConfigError, from_dict
        from pvtpp.models.siamrpn_config import SiamRPNConfig

        d = Path(export_dir)
        manifest = read_manifest(d)
        try:
            self.config = from_dict(
                SiamRPNConfig, manifest.get("config"), source=f"{d / MANIFEST_NAME}[config]"
            )
        except ConfigError as exc:
            raise OnnxExportError(str(exc)) from exc
        self.runtime = runtime or OnnxRuntimeConfig()
        self.manifest = manifest
        self._template = _session(d / manifest["template"], self.runtime)
        self._search = _session(d / manifest["search"], self.runtime)
        self.providers: list[str] = list(self._search.get_providers())
        self._levels = [o.name for o in self._template.get_outputs()]
        self._zf: list[np.ndarray] | None = None
        self._xf: np.ndarray | None = None

    def template(self, z_crop: np.ndarray) -> None:
        self._zf = self._template.run(self._levels, {"z": z_crop})
        self._xf = None

    def search(self, x_crop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._zf is None:
            raise RuntimeError("OnnxSiamRPNNet.search called before template")
        feeds = {"x": x_crop, **dict(zip(self._levels, self._zf))}
        cls, loc, self._xf = self._search.run(["cls", "loc", "xf"], feeds)
        logits = cls[0].reshape(2, -1)  # rows: background, foreground (pysot's channel order)
        top = np.maximum(logits[0], logits[1])
        e_bg, e_fg = np.exp(logits[0] - top), np.exp(logits[1] - top)
        return e_fg / (e_bg + e_fg), loc[0].reshape(4, -1).copy()

    def features(self) -> TrackerFeatures:
        if self._zf is None:
            raise RuntimeError("OnnxSiamRPNNet.features called before template")
        return TrackerFeatures(template=self._zf[-1], search=self._xf)


class OnnxSiamRPNTracker(SiamRPNTracker):
    """:class:`SiamRPNTracker` over an ONNX export (``checkpoint``: the export folder; default the
    shipped export of ``siamrpn-tiny-v1``). Features are numpy arrays."""

    name: ClassVar[str] = "siamrpn-onnx"
    config_class: ClassVar[type] = OnnxRuntimeConfig

    def __init__(self, checkpoint: str | Path | None = None, config: OnnxRuntimeConfig | None = None) -> None:
        net = OnnxSiamRPNNet(DEFAULT_TINY_EXPORT if checkpoint is None else checkpoint, config)
        super().__init__(None, (config or OnnxRuntimeConfig()).threads, net=net)
