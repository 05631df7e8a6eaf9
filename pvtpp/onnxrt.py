"""What every ONNX graph of the project shares: the runtime's settings, sessions, the exporter's opset.

The trackers (:mod:`pvtpp.trackers.onnx_runtime`) and the learned predictors
(:mod:`pvtpp.predictors.onnx_runtime`) export their networks with torch's TorchScript exporter at
:data:`OPSET` and run them with ONNX Runtime and NumPy only (no torch at run time). An export folder
holds the graphs and a ``manifest.json`` (:data:`MANIFEST_NAME`) whose ``format`` and ``version``
say what reads it.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pvtpp.fieldchecks import require_non_negative, require_positive

__all__ = [
    "MANIFEST_NAME",
    "OPSET",
    "PRECISIONS",
    "OnnxExportError",
    "OnnxRuntimeConfig",
    "read_manifest_of",
    "session",
    "sha256_file",
]

log = logging.getLogger(__name__)

MANIFEST_NAME = "manifest.json"
OPSET = 17
#: a manifest's ``precision``: the graphs' weights and arithmetic (inputs and outputs are float32
#: in both; ``float16``: ``--fp16`` exports, :mod:`pvtpp.onnx_fp16`); a manifest without it is float32
PRECISIONS = ("float32", "float16")


class OnnxExportError(ValueError):
    """An export folder that cannot be used (missing file, wrong manifest); the message names it."""


@dataclass(frozen=True)
class OnnxRuntimeConfig:
    """How ONNX Runtime runs a graph (``tracking.tracker_config`` of an ONNX tracker,
    ``tracking.predictor_config`` of an ONNX predictor)."""

    #: execution providers in order of preference; those this onnxruntime lacks are skipped
    #: (``CUDAExecutionProvider``, ``TensorrtExecutionProvider`` on a Jetson build)
    providers: list[str] = field(default_factory=lambda: ["CPUExecutionProvider"])
    #: intra-op threads (1: the networks are small, threads cost more than they gain on a busy CPU)
    threads: int = 1
    #: true: a provider of ``providers`` this onnxruntime lacks is skipped with a warning; false:
    #: refused at start-up, naming it (a board that must not fall back to its CPU)
    skip_missing_providers: bool = True
    #: the GPU the CUDA and TensorRT providers run on
    cuda_device_id: int = 0
    #: TensorRT builds its engine in float16 where it may (``trt_fp16_enable``)
    tensorrt_fp16: bool = False
    #: TensorRT's builder workspace (``trt_max_workspace_size``), MiB
    tensorrt_workspace_mib: int = 1024
    #: where TensorRT keeps the engines it built (minutes on a Jetson; built once), None: not kept
    tensorrt_engine_cache_dir: str | None = None

    def __post_init__(self) -> None:
        if not self.providers or not all(isinstance(p, str) and p for p in self.providers):
            raise ValueError(
                f"providers: expected a non-empty list of provider names, got {self.providers!r}"
            )
        for name in ("threads", "cuda_device_id", "tensorrt_workspace_mib"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool):
                raise ValueError(f"{name}: expected an integer, got {v!r}")
        require_positive(self, "threads", "tensorrt_workspace_mib")
        require_non_negative(self, "cuda_device_id")
        if self.tensorrt_engine_cache_dir is not None and not self.tensorrt_engine_cache_dir:
            raise ValueError("tensorrt_engine_cache_dir: expected a folder or null, got ''")

    def provider_options(self, provider: str) -> dict[str, Any]:
        """The options ONNX Runtime is given for ``provider`` (empty for the CPU provider)."""
        if provider == "CUDAExecutionProvider":
            return {"device_id": self.cuda_device_id}
        if provider == "TensorrtExecutionProvider":
            opts: dict[str, Any] = {
                "device_id": self.cuda_device_id,
                "trt_fp16_enable": self.tensorrt_fp16,
                "trt_max_workspace_size": self.tensorrt_workspace_mib * 1024 * 1024,
            }
            if self.tensorrt_engine_cache_dir is not None:
                opts["trt_engine_cache_enable"] = True
                opts["trt_engine_cache_path"] = self.tensorrt_engine_cache_dir
            return opts
        return {}


def sha256_file(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def read_manifest_of(
    export_dir: str | Path, fmt: str, version: int, graph_keys: tuple[str, ...], writer: str
) -> dict[str, Any]:
    """The manifest of an export folder, checked: its ``format`` is ``fmt``, its ``version`` is
    ``version``, its ``precision`` (if given) one of :data:`PRECISIONS` and the graph file named by each of ``graph_keys`` exists (``writer``: the command
    that writes such a folder, for the error message)."""
    d = Path(export_dir)
    path = d / MANIFEST_NAME
    if not path.is_file():
        raise OnnxExportError(
            f"{d}: not an ONNX export folder (no {MANIFEST_NAME}; write one with `{writer}`)"
        )
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise OnnxExportError(f"{path}: cannot be read as JSON: {exc}") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != fmt:
        raise OnnxExportError(f"{path}: format is not {fmt!r}")
    if manifest.get("version") != version:
        raise OnnxExportError(
            f"{path}: version {manifest.get('version')!r}, this build reads {version} (export again)"
        )
    if manifest.get("precision", PRECISIONS[0]) not in PRECISIONS:
        raise OnnxExportError(
            f"{path}: precision {manifest.get('precision')!r} is not one of {list(PRECISIONS)}"
        )
    for key in graph_keys:
        if not (d / str(manifest.get(key))).is_file():
            what = "graph" if key == "graph" else f"{key} graph"
            raise OnnxExportError(f"{path}: its {what} {manifest.get(key)!r} is missing")
    return manifest


def session(path: Path, runtime: OnnxRuntimeConfig) -> Any:
    """An ONNX Runtime session on ``path`` with those of ``runtime.providers`` this build has, in
    that order, each with its :meth:`~OnnxRuntimeConfig.provider_options`; one it lacks is skipped
    with a warning, or refused with ``skip_missing_providers: false``."""
    import onnxruntime as ort

    available = set(ort.get_available_providers())
    providers = [p for p in runtime.providers if p in available]
    missing = [p for p in runtime.providers if p not in available]
    have = f"onnxruntime {ort.__version__} has {sorted(available)}"
    if missing and not runtime.skip_missing_providers:
        raise OnnxExportError(
            f"providers: {', '.join(missing)} not available ({have}; skip_missing_providers: false)"
        )
    if not providers:
        raise OnnxExportError(
            f"none of the providers {runtime.providers} is available in this onnxruntime ({have})"
        )
    if missing:
        log.warning("%s: providers %s not available, skipped (%s)", path.name, ", ".join(missing), have)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = runtime.threads
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(
        str(path),
        sess_options=opts,
        providers=providers,
        provider_options=[runtime.provider_options(p) for p in providers],
    )
