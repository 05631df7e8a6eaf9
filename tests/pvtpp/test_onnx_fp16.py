"""FP16 exports (``--fp16``): float16 graphs with float32 inputs and outputs, run by ONNX Runtime's
CPU provider here; the tracker loses at most 0.01 AUC, the predictors' forecasts move < 0.05 px."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto

import pvtpp
from pvtpp.cli import main
from pvtpp.clock import VirtualClock
from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.onnx_fp16 import to_float16
from pvtpp.onnxrt import OnnxExportError
from pvtpp.predictors.onnx_runtime import DEFAULT_EXPORTS, OnnxJointPredictor, OnnxMotionPredictor
from pvtpp.trackers.evaluate import first_valid_frame, run_sequence, success_curve
from pvtpp.trackers.onnx_runtime import (
    DEFAULT_TINY_EXPORT,
    FP16_KEEP_FLOAT32,
    OnnxSiamRPNTracker,
    export_siamrpn,
    read_manifest,
)
from tests.pvtpp.predictors.test_onnx_predictors import _sequence_forecasts

FP32, FP16 = TensorProto.FLOAT, TensorProto.FLOAT16


@pytest.fixture(scope="module")
def fp16_tracker_export(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fp16") / "tiny"
    export_siamrpn(pvtpp.load_tracker("siamrpn-tiny-v1").model, out, "siamrpn-tiny-v1", None, fp16=True)
    return out


def _auc(export_dir: Path, seqs) -> float:
    pred, gt = [], []
    for seq in seqs:
        start = first_valid_frame(seq)
        boxes, _ = run_sequence(OnnxSiamRPNTracker(export_dir), seq, VirtualClock(), start, [])
        pred += boxes[1:]
        gt += list(seq.boxes[start + 1 :])
    return float(success_curve(pred, gt).mean())


def test_an_fp16_export_holds_float16_weights_behind_float32_inputs_and_outputs(fp16_tracker_export):
    manifest = read_manifest(fp16_tracker_export)
    assert manifest["precision"] == "float16" and manifest["float32_nodes"] == list(FP16_KEEP_FLOAT32)
    for name in ("template.onnx", "search.onnx"):
        model = onnx.load(str(fp16_tracker_export / name))
        g = model.graph
        assert {i.type.tensor_type.elem_type for i in [*g.input, *g.output]} == {FP32}
        weights = {i.name: i.data_type for i in g.initializer}
        convs = {n.name: weights[n.input[1]] for n in g.node if n.op_type == "Conv"}
        head = {k for k in convs if k.startswith(FP16_KEEP_FLOAT32)}
        assert len(convs) > len(head) and all(convs[k] == FP16 for k in convs.keys() - head)
        assert all(convs[k] == FP32 for k in head) and (name == "template.onnx" or head)


def _one_step_auc(export_dir: Path, seqs) -> float:
    """AUC of one-frame tracks: each frame tracked from the previous frame's ground truth (the
    network's precision without a one-pass run's divergence, which is chaotic at a few frames)."""
    pred, gt = [], []
    for seq in seqs:
        tracker = OnnxSiamRPNTracker(export_dir)
        for i in range(1, len(seq.frames)):
            tracker.init(seq.frames[i - 1], seq.boxes[i - 1])
            pred.append(tracker.track(seq.frames[i]).box)
            gt.append(seq.boxes[i])
    return float(success_curve(pred, gt).mean())


def test_the_fp16_tracker_tracks_each_frame_as_the_fp32_graph_does(fp16_tracker_export):
    seqs = [generate_sequence(s, AerialConfig(n_frames=16)) for s in range(3)]
    fp32, fp16 = _one_step_auc(DEFAULT_TINY_EXPORT, seqs), _one_step_auc(fp16_tracker_export, seqs)
    assert fp32 > 0.5  # the frames are tracked at all
    assert abs(fp16 - fp32) <= 0.003
    # it is another network: its scores are not the FP32 graph's
    seq = seqs[0]
    a, b = OnnxSiamRPNTracker(DEFAULT_TINY_EXPORT), OnnxSiamRPNTracker(fp16_tracker_export)
    a.init(seq.frames[0], seq.boxes[0])
    b.init(seq.frames[0], seq.boxes[0])
    ra, rb = a.track(seq.frames[1]), b.track(seq.frames[1])
    assert ra.score != rb.score and abs(ra.score - rb.score) < 1e-2


@pytest.mark.slow
def test_the_fp16_tracker_loses_at_most_0_01_auc_on_the_evaluation_sequences(fp16_tracker_export):
    # the issue's acceptance on `pvtpp tracker eval`'s default sequences (8 x 150 frames, ~3 min)
    seqs = [generate_sequence(s, AerialConfig(n_frames=150)) for s in range(8)]
    fp32, fp16 = _auc(DEFAULT_TINY_EXPORT, seqs), _auc(fp16_tracker_export, seqs)
    assert fp32 > 0.5
    assert fp16 >= fp32 - 0.01


def test_an_all_float16_graph_runs_and_keeps_float32_edges(tmp_path):
    src = DEFAULT_TINY_EXPORT / "search.onnx"
    result = to_float16(src, tmp_path / "search.onnx")
    g = onnx.load(str(tmp_path / "search.onnx")).graph
    assert result.clipped == 0 and result.weights > 50
    assert all(i.data_type != FP32 for i in g.initializer)
    assert {o.type.tensor_type.elem_type for o in [*g.input, *g.output]} == {FP32}


def test_fp16_predictors_forecast_within_0_05_px_of_the_fp32_graphs(tmp_path, capsys):
    # P_M through the command line
    assert main(["predictor", "export", "pvtpp-m", "--fp16", "--out", str(tmp_path / "m")]) == 0
    capsys.readouterr()
    assert json.loads((tmp_path / "m" / "manifest.json").read_text())["precision"] == "float16"
    graph = onnx.load(str(tmp_path / "m" / "predictor.onnx")).graph
    assert graph.initializer and all(i.data_type == FP16 for i in graph.initializer)
    # P_MV's shipped graph converted
    mv = tmp_path / "mv"
    mv.mkdir()
    shutil.copy(DEFAULT_EXPORTS["joint"] / "manifest.json", mv)
    to_float16(DEFAULT_EXPORTS["joint"] / "predictor.onnx", mv / "predictor.onnx")
    for fp32, fp16 in (
        (OnnxMotionPredictor(), OnnxMotionPredictor(checkpoint=tmp_path / "m")),
        (OnnxJointPredictor(), OnnxJointPredictor(checkpoint=mv)),
    ):
        a, b = np.asarray(_sequence_forecasts(fp32, 12)), np.asarray(_sequence_forecasts(fp16, 12))
        assert a.shape == b.shape == (33, 4)
        diff = np.abs(a - b).max()
        assert 0 < diff < 0.05


def test_a_manifest_with_an_unknown_precision_is_refused(tmp_path):
    shutil.copytree(DEFAULT_TINY_EXPORT, tmp_path / "x")
    m = json.loads((tmp_path / "x" / "manifest.json").read_text())
    (tmp_path / "x" / "manifest.json").write_text(json.dumps({**m, "precision": "int8"}))
    with pytest.raises(OnnxExportError, match="precision 'int8' is not one of"):
        read_manifest(tmp_path / "x")
