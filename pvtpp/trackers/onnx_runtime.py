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
import json
import logging
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from pvtpp.onnxrt import (
    MANIFEST_NAME,
    OPSET,
    PRECISIONS,
    OnnxExportError,
    OnnxRuntimeConfig,
    read_manifest_of,
    session,
    sha256_file,
)
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.trackers.search import ADAPTIVE_UPDATE, SearchConfig, TemplateUpdate
from pvtpp.trackers.siamrpn import SiamRPNNetwork, SiamRPNTracker

__all__ = [
    "DEFAULT_TINY_EXPORT",
    "MANIFEST_NAME",
    "OnnxAdaptiveConfig",
    "OnnxAdaptiveTracker",
    "OnnxExportError",
    "OnnxRuntimeConfig",
    "OnnxSiamRPNNet",
    "OnnxSiamRPNTracker",
    "export_siamrpn",
    "read_manifest",
    "sha256_file",
]

log = logging.getLogger(__name__)

#: what ``manifest.json``'s ``format`` says; ``version`` changes when the graphs' interface does
MANIFEST_FORMAT = "pvtpp-siamrpn-onnx"
MANIFEST_VERSION = 1
#: the shipped export of the default tracker (``pvtpp tracker export siamrpn-tiny-v1 --out ...``)
DEFAULT_TINY_EXPORT = Path(__file__).resolve().parent / "weights" / "siamrpn_tiny_onnx"
#: the nodes a ``--fp16`` export keeps in float32: the RPN head (the depth-wise correlation's long
#: shifted sum and the head's convolutions). All in float16 the default tracker lost 0.013 AUC on
#: the 8 evaluation sequences, more than the 0.01 allowed; with the head in float32, 0.0004
#: (docs/field.md). The backbone and neck, most of the arithmetic, are in float16.
FP16_KEEP_FLOAT32 = ("/rpn_head/",)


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


def export_siamrpn(
    model: Any, out_dir: str | Path, tracker_id: str, checkpoint: str | Path | None, fp16: bool = False
) -> Path:
    """Write ``model`` (a :class:`pvtpp.models.siamrpn.SiamRPN`) as ONNX graphs and a manifest
    into ``out_dir``; returns the manifest's path. ``fp16``: the graphs in float16 with float32
    inputs and outputs (:func:`pvtpp.onnx_fp16.to_float16`). ``model`` itself is not changed."""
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
    if fp16:
        from pvtpp.onnx_fp16 import to_float16

        for name in ("template.onnx", "search.onnx"):
            to_float16(out / name, keep_float32=FP16_KEEP_FLOAT32)
    manifest = {
        "format": MANIFEST_FORMAT,
        "version": MANIFEST_VERSION,
        "tracker": tracker_id,
        "checkpoint": None if checkpoint is None else Path(checkpoint).name,
        "checkpoint_sha256": None if checkpoint is None else sha256_file(checkpoint),
        "opset": OPSET,
        "precision": PRECISIONS[1] if fp16 else PRECISIONS[0],
        "float32_nodes": list(FP16_KEEP_FLOAT32) if fp16 else [],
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
    """The manifest of a tracker export folder, checked (format, version, both graph files present)."""
    return read_manifest_of(
        export_dir, MANIFEST_FORMAT, MANIFEST_VERSION, ("template", "search"), "pvtpp tracker export"
    )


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
        self._template = session(d / manifest["template"], self.runtime)
        self._search = session(d / manifest["search"], self.runtime)
        self.providers: list[str] = list(self._search.get_providers())
        self._levels = [o.name for o in self._template.get_outputs()]
        self._zf: list[np.ndarray] | None = None
        self._xf: np.ndarray | None = None

    def template(self, z_crop: np.ndarray) -> None:
        self._zf = self._template.run(self._levels, {"z": z_crop})
        self._xf = None

    def blend_template(self, z_crop: np.ndarray, rate: float) -> None:
        if self._zf is None:
            raise RuntimeError("OnnxSiamRPNNet.blend_template called before template")
        new = self._template.run(self._levels, {"z": z_crop})
        self._zf = [((1.0 - rate) * a + rate * b).astype(a.dtype) for a, b in zip(self._zf, new)]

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
    #: the GPU is chosen by ``providers`` (CUDA / TensorRT), not by ``tracking.device``
    runs_on_torch_device: ClassVar[bool] = False

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        config: OnnxRuntimeConfig | None = None,
        search: SearchConfig | None = None,
    ) -> None:
        net = OnnxSiamRPNNet(DEFAULT_TINY_EXPORT if checkpoint is None else checkpoint, config)
        super().__init__(None, (config or OnnxRuntimeConfig()).threads, search, net=net)


@dataclasses.dataclass(frozen=True)
class OnnxAdaptiveConfig(OnnxRuntimeConfig):
    """ONNX Runtime's settings and the template update of the default tracker
    (:class:`~pvtpp.trackers.search.TemplateUpdate`, the default as
    :class:`~pvtpp.trackers.siamrpn_adaptive.AdaptiveConfig`'s)."""

    template_update: TemplateUpdate = ADAPTIVE_UPDATE

    def search_config(self) -> SearchConfig:
        return SearchConfig(template_update=self.template_update)


class OnnxAdaptiveTracker(OnnxSiamRPNTracker):
    """``siamrpn-tiny-onnx-adaptive-v1``: the default tracker (``siamrpn-tiny-adaptive-v1``) on ONNX
    Runtime: the shipped export of v1's network with the exemplar updated on confident frames."""

    name: ClassVar[str] = "siamrpn-onnx-adaptive"
    config_class: ClassVar[type] = OnnxAdaptiveConfig

    def __init__(
        self, checkpoint: str | Path | None = None, config: OnnxAdaptiveConfig | None = None
    ) -> None:
        config = config or OnnxAdaptiveConfig()
        super().__init__(checkpoint, config, config.search_config())
