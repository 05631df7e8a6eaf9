"""The learned predictors' ONNX exports (``pvtpp predictor export``) and their ONNX Runtime backend.

The module imports nothing outside the onboard install: the tests that need torch import it
themselves (they are left out of the Python 3.8 selection, ``tests/onboard/selection.py``). The
torch-free tests compare the ONNX Runtime outputs with reference outputs of the torch networks on
the same deterministic inputs (``onnx_reference.json``, kept current by a torch test here).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import pvtpp
from pvtpp.cli import main
from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.onnxrt import OnnxExportError, sha256_file
from pvtpp.predictors.onnx_runtime import (
    DEFAULT_EXPORTS,
    OnnxJointPredictor,
    OnnxPredictorNetwork,
    OnnxVisualPredictor,
    read_predictor_manifest,
)
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import Box, TrackResult
from tests.blocked_imports import NOT_ONBOARD, stdout_without

ROOT = Path(__file__).resolve().parents[3]
REFERENCE = Path(__file__).resolve().parent / "onnx_reference.json"
IDS = {"motion": "pvtpp-m", "visual": "pvtpp-v", "joint": "pvtpp-mv"}
#: (search feature height and width, number of search features given): the normal search region,
#: the long-term tracker's wider one, and the padding phase (fewer than k searches)
CASES = ((31, 31, 3), (47, 47, 3), (31, 31, 1))


def _wave(shape: tuple[int, ...], phase: float) -> np.ndarray:
    """Deterministic float32 values on every machine and numpy version (no random generator)."""
    n = int(np.prod(shape))
    return (np.sin(0.37 * np.arange(n) + phase) * 1.5).astype(np.float32).reshape(shape)


def _motion() -> np.ndarray:
    return (_wave((3, 8), 0.3) * 0.05).astype(np.float32)


def _inputs(h: int, w: int, n_search: int) -> tuple[np.ndarray, list[np.ndarray]]:
    return _wave((256, 7, 7), 1.0), [_wave((256, h, w), 2.0 + i) for i in range(n_search)]


def _feed(predictor, template: np.ndarray, searches: list[np.ndarray]) -> np.ndarray:
    """The predictor's raw output for the motion input of :func:`_motion` and these features."""
    predictor.reset(Box(300, 200, 40, 30), 0)
    if predictor.requires_features:
        predictor._template = predictor._feature(template, "template")
        for s in searches:
            predictor._search.append(predictor._feature(s, "search"))
    return predictor.raw_numpy(_motion())


def _sequence_forecasts(predictor, n_frames: int = 10) -> list[list[float]]:
    """Forecasts of ``predictor`` along a synthetic sequence tracked by the ONNX tracker."""
    tracker = pvtpp.load_tracker("siamrpn-tiny-onnx-v1")
    seq = generate_sequence(2, AerialConfig(n_frames=n_frames))
    tracker.init(seq.frames[0], seq.boxes[0])
    predictor.reset(seq.boxes[0], 0)
    out = []
    first = True
    for i in range(1, n_frames):
        o = tracker.track(seq.frames[i])
        f = tracker.features()
        feats = TrackerFeatures(f.template if first else None, f.search)
        first = False
        predictor.update(TrackResult(i, o.box, o.score, i / 30, (i + 1.4) / 30), feats)
        for p in predictor.predict([i + 1.4, i + 2.0, i + 3.5]):
            out.append([p.box.x_px, p.box.y_px, p.box.w_px, p.box.h_px])
    return out


# ----- torch-free (the onboard selection runs these on Python 3.8) ---------------------------------
@pytest.mark.parametrize("kind", sorted(DEFAULT_EXPORTS))
def test_the_onnx_runtime_equals_the_torch_networks_on_reference_inputs(kind):
    reference = json.loads(REFERENCE.read_text())[kind]
    predictor = pvtpp.load_predictor(f"{IDS[kind]}-onnx")
    for (h, w, n), expected in zip(CASES, reference):
        raw = _feed(predictor, *_inputs(h, w, n))
        assert raw.shape == (12, 4)
        np.testing.assert_allclose(raw, np.asarray(expected), rtol=0, atol=1e-4)


def test_the_shipped_exports_are_of_the_shipped_weights():
    for kind, folder in DEFAULT_EXPORTS.items():
        m = read_predictor_manifest(folder, expect_kind=kind)
        assert m["predictor"] == IDS[kind]
        weights = ROOT / "pvtpp" / "predictors" / "weights" / m["checkpoint"]
        # re-export (`pvtpp predictor export ID --out pvtpp/predictors/weights/<name>_onnx`) after retraining
        assert m["checkpoint_sha256"] == sha256_file(weights), f"{folder} is stale: export it again"


def test_onnx_p_mv_forecasts_along_a_tracked_sequence_without_torch():
    code = (
        "import pvtpp, json\n"
        "from tests.pvtpp.predictors.test_onnx_predictors import _sequence_forecasts\n"
        "p = pvtpp.load_predictor('pvtpp-mv-onnx')\n"
        "print(json.dumps(_sequence_forecasts(p, 6)))\n"
        "import sys; print('torch' in sys.modules)\n"
    )
    out = stdout_without(NOT_ONBOARD, code, timeout_s=300).decode().split("\n")
    boxes = np.asarray(json.loads(out[0]))
    assert out[1] == "False"
    assert boxes.shape == (15, 4) and np.isfinite(boxes).all()
    # forecasts lie near the tracked target (the sequence's boxes are 20-120 px, in a 640 x 480 frame)
    assert (boxes[:, 2] > 5).all() and (boxes[:, 0] > -100).all() and (boxes[:, 0] < 740).all()


def test_bad_export_folders_are_refused_naming_what_is_wrong(tmp_path):
    with pytest.raises(OnnxExportError, match="no manifest.json"):
        OnnxPredictorNetwork(tmp_path)
    mv = tmp_path / "mv"
    shutil.copytree(DEFAULT_EXPORTS["joint"], mv)
    with pytest.raises(OnnxExportError, match="a joint predictor's graph, where a visual one is needed"):
        OnnxVisualPredictor(checkpoint=mv)
    manifest = json.loads((mv / "manifest.json").read_text())
    for key, value, message in (
        ("format", "pvtpp-siamrpn-onnx", "format is not 'pvtpp-predictor-onnx'"),
        ("version", 9, "version 9, this build reads 1"),
        ("graph", "gone.onnx", "its graph 'gone.onnx' is missing"),
        ("inputs", ["motion"], "a joint graph takes"),
        ("num_output", 0, "num_output must be a positive integer"),
        ("motion_factor", "yes", "motion_factor must be true or false"),
    ):
        (mv / "manifest.json").write_text(json.dumps({**manifest, key: value}))
        with pytest.raises(OnnxExportError, match=message):
            OnnxJointPredictor(checkpoint=mv)
    (mv / "manifest.json").write_text(json.dumps({**manifest, "schedule": {"pad": "mirror"}}))
    with pytest.raises(OnnxExportError, match="pad"):
        OnnxJointPredictor(checkpoint=mv)


def test_a_nan_feature_is_refused_naming_the_frame():
    p = OnnxVisualPredictor()
    p.reset(Box(300, 200, 40, 30), 0)
    bad = np.full((1, 256, 31, 31), np.nan, dtype=np.float32)
    with pytest.raises(ValueError, match="features of frame 1 \\(template\\).*NaN"):
        p.update(
            TrackResult(1, Box(302, 200, 40, 30), 0.9, 0.0, 0.05), TrackerFeatures(bad[:, :, :7, :7], bad)
        )


# ----- against torch ---------------------------------------------------------------------------------
def test_the_reference_outputs_are_the_torch_networks_outputs():
    reference = json.loads(REFERENCE.read_text())
    for kind, pid in IDS.items():
        predictor = pvtpp.load_predictor(pid)
        for (h, w, n), expected in zip(CASES, reference[kind]):
            raw = _feed(predictor, *_inputs(h, w, n))
            np.testing.assert_allclose(raw, np.asarray(expected), rtol=0, atol=1e-6)


def test_onnx_forecasts_equal_the_torch_predictors_along_a_tracked_sequence():
    for pid in IDS.values():
        a = np.asarray(_sequence_forecasts(pvtpp.load_predictor(pid)))
        b = np.asarray(_sequence_forecasts(pvtpp.load_predictor(f"{pid}-onnx")))
        assert a.shape == b.shape == (27, 4)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-3)


@pytest.mark.slow
def test_pvtpp_predictor_export_writes_a_graph_equal_to_the_shipped_one(tmp_path, capsys):
    assert main(["predictor", "export", "pvtpp-mv", "--out", str(tmp_path / "x")]) == 0
    assert "predictor.onnx, manifest.json" in capsys.readouterr().out
    template, searches = _inputs(31, 31, 3)
    fresh = _feed(OnnxJointPredictor(checkpoint=tmp_path / "x"), template, searches)
    shipped = _feed(OnnxJointPredictor(), template, searches)
    np.testing.assert_allclose(fresh, shipped, rtol=0, atol=1e-6)


def test_export_refuses_what_is_not_a_learned_predictor(tmp_path, capsys):
    assert main(["predictor", "export", "kf", "--out", str(tmp_path / "x")]) == 2
    assert "kf is not a learned predictor with weights" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
