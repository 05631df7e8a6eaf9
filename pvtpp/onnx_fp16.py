"""An exported FP32 ONNX graph rewritten in float16, its inputs and outputs kept float32.

:func:`to_float16` is what ``pvtpp tracker export --fp16`` and ``pvtpp predictor export --fp16``
run on each graph they write: every float32 weight, constant and cast inside the graph becomes
float16, each float32 graph input is cast to float16 where the graph reads it and each float32
output is cast back, so the runtime feeds and reads the same arrays as the FP32 graph does (the
ONNX tracker and predictors need no change). A weight beyond float16's range is clipped to it
(counted in the result). It needs the ``onnx`` package (installed with torch's exporter, not on the
onboard install, which only runs the graphs).

ONNX Runtime's CPU provider runs such a graph (on x86-64 its float16 kernels cast to float32
inside, so the CPU gains nothing and the graph is here to be checked); the CUDA and TensorRT
providers run it in half precision.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Fp16Conversion", "add_export_options", "to_float16"]

_FP16_MAX = float(np.finfo(np.float16).max)


@dataclass(frozen=True)
class Fp16Conversion:
    """What :func:`to_float16` changed in one graph."""

    weights: int  #: float32 initializers and constants stored as float16
    casts: int  #: Cast nodes added at the float32 inputs and outputs
    clipped: int  #: weight values beyond float16's range, clipped to ±65504


def _half(arr: np.ndarray) -> tuple[np.ndarray, int]:
    clipped = int(np.count_nonzero(np.abs(arr) > _FP16_MAX))
    return np.clip(arr, -_FP16_MAX, _FP16_MAX).astype(np.float16), clipped


def _tensor_to_half(tensor: Any) -> int:
    """Rewrite one float32 TensorProto in place as float16; returns the values clipped."""
    from onnx import numpy_helper

    half, clipped = _half(numpy_helper.to_array(tensor))
    tensor.CopyFrom(numpy_helper.from_array(half, tensor.name))
    return clipped


def _float_tensors(model: Any) -> set[str]:
    """Names of the float32 tensors of ``model``'s main graph (inferred)."""
    from onnx import TensorProto, shape_inference

    fp32 = TensorProto.FLOAT
    g = shape_inference.infer_shapes(model).graph
    names = {v.name for v in [*g.value_info, *g.input, *g.output] if v.type.tensor_type.elem_type == fp32}
    names |= {i.name for i in g.initializer if i.data_type == fp32}
    for node in g.node:
        if node.op_type == "Constant" and node.attribute and node.attribute[0].t.data_type == fp32:
            names.update(node.output)
    return names


def to_float16(
    path: str | Path, out: str | Path | None = None, keep_float32: tuple[str, ...] = ()
) -> Fp16Conversion:
    """Rewrite the ONNX graph at ``path`` in float16 (written to ``out``, default over ``path``),
    its float32 inputs and outputs kept float32 with Cast nodes at the edges. ``keep_float32``:
    name prefixes of nodes that stay in float32 (casts are put where the precisions meet)."""
    import onnx
    from onnx import AttributeProto, TensorProto, helper

    fp32, fp16 = TensorProto.FLOAT, TensorProto.FLOAT16
    model = onnx.load(str(path))
    graph = model.graph
    floats = _float_tensors(model)
    half_node = [not n.name.startswith(keep_float32) if keep_float32 else True for n in graph.node]
    consumers: dict[str, list[bool]] = {}
    for node, half in zip(graph.node, half_node):
        for x in node.input:
            consumers.setdefault(x, []).append(half)
    # where each float tensor is held: a node's outputs in the node's precision, graph inputs in
    # float32, a weight or constant in float16 when every reader is a float16 node
    home: dict[str, bool] = {i.name: False for i in graph.input}
    weights = clipped = 0
    for init in graph.initializer:
        if init.data_type == fp32 and all(consumers.get(init.name, [False])):
            clipped += _tensor_to_half(init)
            weights += 1
            home[init.name] = True
        else:
            home[init.name] = False
    for node, half in zip(graph.node, half_node):
        if node.op_type == "Constant":
            half = all(consumers.get(node.output[0], [False]))
        for attr in node.attribute:
            if half and attr.type == AttributeProto.TENSOR and attr.t.data_type == fp32:
                clipped += _tensor_to_half(attr.t)
                weights += 1
            if attr.type == AttributeProto.GRAPH:
                raise ValueError(f"{path}: node {node.name!r} has a subgraph; not converted")
            if half and node.op_type == "Cast" and attr.name == "to" and attr.i == fp32:
                attr.i = fp16
        for y in node.output:
            home[y] = half
    casts: dict[tuple[str, bool], Any] = {}

    def read_as(name: str, half: bool) -> str:
        if name not in floats or home.get(name, False) == half:
            return name
        key = (name, half)
        if key not in casts:
            suffix = "fp16" if half else "fp32"
            casts[key] = helper.make_node(
                "Cast", [name], [f"{name}__{suffix}"], to=fp16 if half else fp32, name=f"{name}__to_{suffix}"
            )
        return casts[key].output[0]

    nodes: list[Any] = []
    emitted = 0
    for node, half in zip(graph.node, half_node):
        node.input[:] = [read_as(x, half) for x in node.input]
        new = list(casts.values())[emitted:]  # the casts this node reads, before it
        nodes.extend(new)
        emitted += len(new)
        nodes.append(node)
    outputs = {o.name for o in graph.output if o.type.tensor_type.elem_type == fp32}
    tail = []
    for node in nodes:
        for i, y in enumerate(node.output):
            if y in outputs and home[y]:
                node.output[i] = f"{y}__fp16"
                tail.append(helper.make_node("Cast", [node.output[i]], [y], to=fp32, name=f"{y}__out"))
    for node in nodes:  # readers of a renamed output read the float16 tensor it now is
        node.input[:] = [f"{x}__fp16" if x in outputs and home.get(x) else x for x in node.input]
    del graph.node[:]
    graph.node.extend(nodes + tail)
    del graph.value_info[:]  # the intermediate types changed; the runtime infers them again
    onnx.checker.check_model(model)
    onnx.save(model, str(out if out is not None else path))
    return Fp16Conversion(weights=weights, casts=len(casts) + len(tail), clipped=clipped)


def add_export_options(parser: Any) -> None:
    """The options every ``export`` sub-command shares (the tracker's and the predictors'):
    ``--fp16`` and ``--out``."""
    parser.add_argument(
        "--fp16",
        action="store_true",
        help="weights and arithmetic in float16, inputs and outputs float32 (for the CUDA / TensorRT providers)",
    )
    parser.add_argument("--out", type=Path, required=True, help="folder to write")
