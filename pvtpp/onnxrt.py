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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pvtpp.fieldchecks import require_positive

__all__ = [
    "MANIFEST_NAME",
    "OPSET",
    "OnnxExportError",
    "OnnxRuntimeConfig",
    "read_manifest_of",
    "session",
    "sha256_file",
]

MANIFEST_NAME = "manifest.json"
OPSET = 17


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


def read_manifest_of(
    export_dir: str | Path, fmt: str, version: int, graph_keys: tuple[str, ...], writer: str
) -> dict[str, Any]:
    """The manifest of an export folder, checked: its ``format`` is ``fmt``, its ``version`` is
    ``version`` and the graph file named by each of ``graph_keys`` exists (``writer``: the command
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
    for key in graph_keys:
        if not (d / str(manifest.get(key))).is_file():
            what = "graph" if key == "graph" else f"{key} graph"
            raise OnnxExportError(f"{path}: its {what} {manifest.get(key)!r} is missing")
    return manifest


def session(path: Path, runtime: OnnxRuntimeConfig) -> Any:
    """An ONNX Runtime session on ``path`` with the first of ``runtime.providers`` this build has."""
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
