"""The learned PVT++ predictors (P_M, P_V, P_MV) as ONNX graphs, run by ONNX Runtime without torch.

:func:`export_predictor` writes one folder: ``predictor.onnx`` (the network: inputs by kind, see
:data:`GRAPH_INPUTS`, output ``raw``: 1 x N x 4, the raw motions before the motion factor) and
``manifest.json`` (format :data:`MANIFEST_FORMAT`: the kind, the predictor id, the source
checkpoint's sha256, k and N, the motion factor, the motion convention, the schedule and the feature
shapes the graph was traced with). The visual encoder's depth-wise correlation is exported in its
shifted-sum form (:func:`pvtpp.models.rpn.use_export_xcorr`), so the template feature's size is
fixed by the export (7 x 7 for the default tracker) and the search feature's height and width are
dynamic (the long-term tracker's wider search gives a larger one).

:class:`OnnxMotionPredictor` (``pvtpp-m-onnx``), :class:`OnnxVisualPredictor` (``pvtpp-v-onnx``)
and :class:`OnnxJointPredictor` (``pvtpp-mv-onnx``) are the learned predictors of
:mod:`pvtpp.predictors.learned` (the same history, motion input, motion factor, schedule and box
conversion) over such a folder (``checkpoint``: an export folder; default the shipped export of the
shipped weights, ``weights/<name>_onnx/``). Their features are NumPy arrays, as the ONNX tracker
(``siamrpn-tiny-onnx-v1``) gives them, so P_V and P_MV fly on an onboard install (no torch) and on a
Jetson's CUDA / TensorRT providers (:class:`~pvtpp.onnxrt.OnnxRuntimeConfig`).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import warnings
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from pvtpp import onnxrt
from pvtpp.onnxrt import MANIFEST_NAME, OnnxExportError, OnnxRuntimeConfig
from pvtpp.predictors.base import Predictor
from pvtpp.predictors.learned import LearnedPredictor, ScheduleConfig

__all__ = [
    "DEFAULT_EXPORTS",
    "GRAPH_INPUTS",
    "MANIFEST_FORMAT",
    "OnnxJointPredictor",
    "OnnxMotionPredictor",
    "OnnxPredictorNetwork",
    "OnnxVisualPredictor",
    "export_predictor",
    "read_predictor_manifest",
]

MANIFEST_FORMAT = "pvtpp-predictor-onnx"
MANIFEST_VERSION = 1
GRAPH = "predictor.onnx"
#: the graph's inputs by network kind, in the network's ``forward`` order: ``motion`` 1 x k x 8
#: float32, ``template`` 1 x C x h x w, ``search`` 1 x k x C x H x W (the k newest, oldest first)
GRAPH_INPUTS: dict[str, tuple[str, ...]] = {
    "motion": ("motion",),
    "visual": ("template", "search"),
    "joint": ("motion", "template", "search"),
}
_WEIGHTS = Path(__file__).resolve().parent / "weights"
#: the shipped exports of the shipped weights (``pvtpp predictor export ID --out ...``)
DEFAULT_EXPORTS: dict[str, Path] = {
    "motion": _WEIGHTS / "pvtpp_m_onnx",
    "visual": _WEIGHTS / "pvtpp_v_onnx",
    "joint": _WEIGHTS / "pvtpp_mv_onnx",
}


# ----- export (needs torch) ------------------------------------------------------------------------
def export_predictor(
    predictor: LearnedPredictor,
    out_dir: str | Path,
    predictor_id: str,
    template_chw: tuple[int, int, int] = (256, 7, 7),
    search_hw: tuple[int, int] = (31, 31),
    fp16: bool = False,
) -> Path:
    """Write ``predictor``'s network as ``predictor.onnx`` and a manifest into ``out_dir``; returns
    the manifest's path. ``template_chw`` / ``search_hw``: the tracker's feature sizes (those of the
    default tracker by default; the template's is fixed in the graph). ``fp16``: the graph in
    float16 with float32 inputs and outputs (:func:`pvtpp.onnx_fp16.to_float16`). The predictor
    is not changed."""
    import torch

    from pvtpp.models.rpn import use_export_xcorr

    kind = predictor.kind
    if kind not in GRAPH_INPUTS:
        raise OnnxExportError(
            f"{predictor_id}: kind {kind!r} has no ONNX graph (one of {sorted(GRAPH_INPUTS)})"
        )
    if not isinstance(predictor.network, torch.nn.Module):
        raise OnnxExportError(
            f"{predictor_id}: its network is not a torch module ({type(predictor.network).__name__}); "
            "export from the .pt checkpoint with torch installed"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    net = use_export_xcorr(copy.deepcopy(predictor.network).float().cpu()).eval()
    k, n = int(net.num_input), int(net.num_output)
    c, h, w = template_chw
    examples = {
        "motion": torch.zeros(1, k, 8),
        "template": torch.zeros(1, c, h, w),
        "search": torch.zeros(1, k, c, *search_hw),
    }
    names = GRAPH_INPUTS[kind]
    dynamic = {"search": {3: "search_h", 4: "search_w"}} if "search" in names else None
    with warnings.catch_warnings():
        # the TorchScript exporter (exact for these static graphs, and fast) warns that it is legacy
        warnings.simplefilter("ignore")
        torch.onnx.export(
            net,
            tuple(examples[name] for name in names),
            str(out / GRAPH),
            dynamo=False,
            opset_version=onnxrt.OPSET,
            input_names=list(names),
            output_names=["raw"],
            dynamic_axes=dynamic,
        )
    if fp16:
        from pvtpp.onnx_fp16 import to_float16

        to_float16(out / GRAPH)
    ckpt = predictor.checkpoint_path
    manifest = {
        "format": MANIFEST_FORMAT,
        "version": MANIFEST_VERSION,
        "predictor": predictor_id,
        "kind": kind,
        "checkpoint": None if ckpt is None else ckpt.name,
        "checkpoint_sha256": None if ckpt is None else onnxrt.sha256_file(ckpt),
        "opset": onnxrt.OPSET,
        "precision": onnxrt.PRECISIONS[1] if fp16 else onnxrt.PRECISIONS[0],
        "graph": GRAPH,
        "inputs": list(names),
        "num_input": k,
        "num_output": n,
        "template_chw": list(template_chw) if "template" in names else None,
        "motion_factor": bool(predictor.motion_factor),
        "motion_convention": predictor.motion_convention,
        "schedule": dataclasses.asdict(predictor.schedule),
    }
    path = out / MANIFEST_NAME
    path.write_text(json.dumps(manifest, indent=2) + "\n")
    return path


# ----- runtime (onnxruntime and numpy only) --------------------------------------------------------
def read_predictor_manifest(export_dir: str | Path, expect_kind: str | None = None) -> dict[str, Any]:
    """The manifest of a predictor export folder, checked (format, version, graph present, kind,
    inputs and sizes); ``expect_kind``: the network kind the reader needs."""
    d = Path(export_dir)
    m = onnxrt.read_manifest_of(d, MANIFEST_FORMAT, MANIFEST_VERSION, ("graph",), "pvtpp predictor export")
    where = d / MANIFEST_NAME
    kind = m.get("kind")
    if kind not in GRAPH_INPUTS:
        raise OnnxExportError(f"{where}: kind {kind!r} is not one of {sorted(GRAPH_INPUTS)}")
    if expect_kind is not None and kind != expect_kind:
        raise OnnxExportError(f"{where}: a {kind} predictor's graph, where a {expect_kind} one is needed")
    if m.get("inputs") != list(GRAPH_INPUTS[kind]):
        raise OnnxExportError(
            f"{where}: inputs {m.get('inputs')!r}, a {kind} graph takes {list(GRAPH_INPUTS[kind])}"
        )
    for key in ("num_input", "num_output"):
        v = m.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise OnnxExportError(f"{where}: {key} must be a positive integer, got {v!r}")
    if not isinstance(m.get("motion_factor"), bool):
        raise OnnxExportError(f"{where}: motion_factor must be true or false, got {m.get('motion_factor')!r}")
    if not isinstance(m.get("schedule"), dict):
        raise OnnxExportError(f"{where}: schedule must be a mapping, got {m.get('schedule')!r}")
    return m


class OnnxPredictorNetwork:
    """One predictor export folder's graph in an ONNX Runtime session (numpy in, numpy out). It has
    the attributes :class:`~pvtpp.predictors.learned.LearnedPredictor` reads of a network."""

    def __init__(
        self, export_dir: str | Path, runtime: OnnxRuntimeConfig | None = None, expect_kind: str | None = None
    ) -> None:
        d = Path(export_dir)
        self.manifest = read_predictor_manifest(d, expect_kind)
        self.kind: str = self.manifest["kind"]
        self.num_input = int(self.manifest["num_input"])
        self.num_output = int(self.manifest["num_output"])
        self.runtime = runtime or OnnxRuntimeConfig()
        self._session = onnxrt.session(d / self.manifest["graph"], self.runtime)
        self.providers: list[str] = list(self._session.get_providers())
        self.inputs: tuple[str, ...] = GRAPH_INPUTS[self.kind]

    def to(self, device: Any) -> OnnxPredictorNetwork:
        return self

    def eval(self) -> OnnxPredictorNetwork:
        return self

    def run(self, feeds: dict[str, np.ndarray]) -> np.ndarray:
        """The raw output (N x 4, float64) for one input of each of :attr:`inputs` (batch 1)."""
        (raw,) = self._session.run(["raw"], {name: feeds[name] for name in self.inputs})
        return np.asarray(raw[0], dtype=np.float64)


def _feature_array(x: Any, where: str) -> np.ndarray:
    """A (1 x) C x H x W feature as a float32 C x H x W array (a torch tensor is taken too)."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    a = np.asarray(x, dtype=np.float32)
    if a.ndim == 4 and a.shape[0] == 1:
        a = a[0]
    if a.ndim != 3:
        raise ValueError(f"{where}: expected a (1×)3-D feature, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{where}: feature contains NaN or infinite values")
    return a


class _OnnxLearned(LearnedPredictor):
    """A learned predictor whose network is an :class:`OnnxPredictorNetwork` (features in NumPy)."""

    #: ``tracking.predictor_config``: the ONNX Runtime providers (CUDA / TensorRT on a Jetson) and threads
    config_class: ClassVar[type] = OnnxRuntimeConfig
    #: the GPU is chosen by ``providers`` (CUDA / TensorRT), not by ``tracking.device``
    runs_on_torch_device: ClassVar[bool] = False

    def __init__(
        self,
        fps: float = 30.0,
        checkpoint: str | Path | None = None,
        config: OnnxRuntimeConfig | None = None,
        schedule: ScheduleConfig | None = None,
    ) -> None:
        """``checkpoint``: an export folder (or its graph file); default the shipped export
        (:attr:`default_checkpoint` is its graph, which run.json's provenance hashes)."""
        path = Path(checkpoint) if checkpoint is not None else DEFAULT_EXPORTS[self.kind]
        export_dir = path.parent if path.is_file() else path
        net = OnnxPredictorNetwork(export_dir, config, expect_kind=self.kind)
        m = net.manifest
        if schedule is None:
            from pvtpp.config import ConfigError, from_dict

            try:
                schedule = from_dict(
                    ScheduleConfig, m["schedule"], source=f"{export_dir / MANIFEST_NAME}[schedule]"
                )
            except ConfigError as exc:
                raise OnnxExportError(str(exc)) from exc
        super().__init__(
            fps,
            network=net,
            schedule=schedule,
            motion_factor=m["motion_factor"],
            motion_convention=m.get("motion_convention"),
            fast_path=False,
        )
        self.checkpoint_path = export_dir

    def use_device(self, device: str) -> None:
        Predictor.use_device(self, device)  # refused: the providers place the graph

    def _feature(self, x: Any, where: str) -> np.ndarray:
        return _feature_array(x, where)

    @staticmethod
    def _zeros_like(x: Any) -> np.ndarray:
        return np.zeros_like(x)

    def raw_numpy(self, x: np.ndarray) -> np.ndarray:
        feeds = {"motion": x[None].astype(np.float32)}
        if self.requires_features:
            feeds["template"] = self._template[None]
            feeds["search"] = np.stack(self._padded_search())[None]
        return self.network.run(feeds)


class OnnxMotionPredictor(_OnnxLearned):
    """``pvtpp-m-onnx``: P_M from its ONNX export (default: the shipped export of ``pvtpp-m``)."""

    name: ClassVar[str] = "pvtpp-m-onnx"
    kind: ClassVar[str] = "motion"
    default_checkpoint = DEFAULT_EXPORTS["motion"] / GRAPH


class OnnxVisualPredictor(_OnnxLearned):
    """``pvtpp-v-onnx``: P_V from its ONNX export (default: the shipped export of ``pvtpp-v``,
    for the default tracker's features)."""

    name: ClassVar[str] = "pvtpp-v-onnx"
    kind: ClassVar[str] = "visual"
    default_checkpoint = DEFAULT_EXPORTS["visual"] / GRAPH


class OnnxJointPredictor(_OnnxLearned):
    """``pvtpp-mv-onnx``: P_MV from its ONNX export (default: the shipped export of ``pvtpp-mv``,
    for the default tracker's features)."""

    name: ClassVar[str] = "pvtpp-mv-onnx"
    kind: ClassVar[str] = "joint"
    default_checkpoint = DEFAULT_EXPORTS["joint"] / GRAPH
