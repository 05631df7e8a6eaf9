"""The exportable correlation, the ONNX export of the default tracker and its ONNX Runtime backend."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import pvtpp
from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.models.rpn import xcorr_depthwise, xcorr_depthwise_shifted
from pvtpp.trackers.onnx_runtime import (
    DEFAULT_TINY_EXPORT,
    OnnxExportError,
    OnnxRuntimeConfig,
    OnnxSiamRPNNet,
    OnnxSiamRPNTracker,
    read_manifest,
    sha256_file,
)
from pvtpp.trackers.siamrpn import DEFAULT_TINY_WEIGHTS, SiamRPNTracker, get_subwindow
from tests.blocked_imports import stdout_without

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize(("batch", "search", "kernel"), [(1, 31, 5), (2, 47, 5), (1, 29, 7), (3, 20, 3)])
def test_the_shifted_correlation_equals_the_grouped_conv_form(batch, search, kernel):
    g = torch.Generator().manual_seed(search * kernel + batch)
    x = torch.randn(batch, 48, search, search + 4, generator=g) * 3
    k = torch.randn(batch, 48, kernel, kernel, generator=g)
    ref = xcorr_depthwise(x, k)
    out = xcorr_depthwise_shifted(x, k)
    assert out.shape == ref.shape
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-4)


def test_the_shipped_export_is_of_the_shipped_default_weights():
    manifest = read_manifest(DEFAULT_TINY_EXPORT)
    assert manifest["tracker"] == "siamrpn-tiny-v1"
    # re-export (`pvtpp tracker export --out pvtpp/trackers/weights/siamrpn_tiny_onnx`) after retraining
    assert manifest["checkpoint_sha256"] == sha256_file(DEFAULT_TINY_WEIGHTS)


def _crops(seq, tracker):
    t = tracker.config.track
    avg = np.mean(seq.frames[0], axis=(0, 1))
    b = seq.boxes[0]
    centre = np.array([b.x_px + (b.w_px - 1) / 2, b.y_px + (b.h_px - 1) / 2])
    z = get_subwindow(seq.frames[0], centre, t.exemplar_size, 60, avg)
    xs = [get_subwindow(seq.frames[1], centre, size, size * 1.1, avg) for size in (t.instance_size, 383)]
    return z, xs


def test_raw_outputs_equal_torch_on_saved_crops_including_a_larger_search_region():
    seq = generate_sequence(3, AerialConfig(n_frames=2))
    torch_tracker = SiamRPNTracker.tiny()
    onnx_net = OnnxSiamRPNNet(DEFAULT_TINY_EXPORT)
    z, xs = _crops(seq, torch_tracker)
    torch_tracker.net.template(z)
    onnx_net.template(z)
    np.testing.assert_allclose(
        onnx_net.features().template, torch_tracker.net.features().template.numpy(), atol=1e-4, rtol=1e-4
    )
    for x in xs:
        (s_t, d_t), (s_o, d_o) = torch_tracker.net.search(x), onnx_net.search(x)
        assert s_o.shape == s_t.shape and d_o.shape == d_t.shape
        np.testing.assert_allclose(s_o, s_t, atol=1e-4)
        np.testing.assert_allclose(d_o, d_t, atol=1e-4, rtol=1e-4)
        np.testing.assert_allclose(
            onnx_net.features().search, torch_tracker.net.features().search.numpy(), atol=1e-3, rtol=1e-4
        )


def test_the_onnx_tracker_tracks_like_the_torch_tracker_within_half_a_pixel():
    seq = generate_sequence(3, AerialConfig(n_frames=40))
    torch_tracker = pvtpp.load_tracker("siamrpn-tiny-v1")
    onnx_tracker = pvtpp.load_tracker("siamrpn-tiny-onnx-v1")
    assert isinstance(onnx_tracker, OnnxSiamRPNTracker) and onnx_tracker.model is None
    torch_tracker.init(seq.frames[0], seq.boxes[0])
    onnx_tracker.init(seq.frames[0], seq.boxes[0])
    moved = 0.0
    for frame in seq.frames[1:]:
        a, b = torch_tracker.track(frame), onnx_tracker.track(frame)
        moved = max(moved, a.box.center_distance_px(seq.boxes[0]))
        for u, v in zip(
            (a.box.x_px, a.box.y_px, a.box.w_px, a.box.h_px), (b.box.x_px, b.box.y_px, b.box.w_px, b.box.h_px)
        ):
            assert abs(u - v) <= 0.5
        assert abs(a.score - b.score) <= 1e-3
    assert moved > 5  # the boxes compared are of a moving target
    assert tuple(onnx_tracker.features().search.shape) == (1, 256, 31, 31)


def test_a_bad_export_folder_or_provider_is_named_in_one_line(tmp_path):
    with pytest.raises(OnnxExportError, match="no manifest.json"):
        OnnxSiamRPNNet(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"format": "pvtpp-siamrpn-onnx", "version": 99}))
    with pytest.raises(OnnxExportError, match="version 99"):
        OnnxSiamRPNNet(tmp_path)
    with pytest.raises(OnnxExportError, match="none of the providers"):
        OnnxSiamRPNNet(DEFAULT_TINY_EXPORT, OnnxRuntimeConfig(providers=["NoSuchExecutionProvider"]))
    with pytest.raises(ValueError, match="threads"):
        OnnxRuntimeConfig(threads=0)


def test_the_onnx_tracker_runs_with_torch_blocked():
    code = (
        "import pvtpp\n"
        "from pvtpp.data.aerial import AerialConfig, generate_sequence\n"
        "seq = generate_sequence(3, AerialConfig(n_frames=3))\n"
        "t = pvtpp.load_tracker('siamrpn-tiny-onnx')\n"
        "t.init(seq.frames[0], seq.boxes[0])\n"
        "print(t.track(seq.frames[1]).box.center_distance_px(seq.boxes[1]) < 10, 'torch' in sys.modules)\n"
    )
    assert stdout_without(["torch"], code).split() == [b"True", b"False"]


@pytest.mark.slow
def test_pvtpp_tracker_export_writes_graphs_that_load(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "pvtpp.cli", "tracker", "export", "--out", str(tmp_path / "x")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert read_manifest(tmp_path / "x")["checkpoint_sha256"] == sha256_file(DEFAULT_TINY_WEIGHTS)
    seq = generate_sequence(3, AerialConfig(n_frames=4))
    a, b = SiamRPNTracker.tiny(), OnnxSiamRPNTracker(tmp_path / "x")
    a.init(seq.frames[0], seq.boxes[0])
    b.init(seq.frames[0], seq.boxes[0])
    for frame in seq.frames[1:]:
        assert a.track(frame).box.center_distance_px(b.track(frame).box) <= 0.5


def test_export_refuses_a_tracker_without_weights():
    out = subprocess.run(
        [sys.executable, "-m", "pvtpp.cli", "tracker", "export", "siamrpn-r50", "--out", "unused"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 2
    assert "give --checkpoint" in out.stderr
