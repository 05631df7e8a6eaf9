"""The torch tracker and predictors on ``tracking.device`` (the CPU here; CUDA needs a GPU)."""

from __future__ import annotations

import numpy as np
import pytest

import pvtpp
from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import TrackResult


def _xywh(b):
    return (b.x_px, b.y_px, b.w_px, b.h_px)


def _boxes(tracker, seq):
    tracker.init(seq.frames[0], seq.boxes[0])
    return [_xywh(tracker.track(f).box) for f in seq.frames[1:]]


def test_the_torch_tracker_on_the_cpu_device_tracks_as_before():
    seq = generate_sequence(3, AerialConfig(n_frames=8))
    moved = pvtpp.load_tracker("siamrpn-tiny-v1")
    assert moved.runs_on_torch_device
    moved.use_device("cpu")
    assert moved.net.device == "cpu"
    assert _boxes(moved, seq) == _boxes(pvtpp.load_tracker("siamrpn-tiny-v1"), seq)
    assert moved.features().search.device.type == "cpu"


def test_trackers_and_predictors_not_on_torch_refuse_a_device():
    for tid in ("siamrpn-tiny-onnx-v1", "opencv-mil-v1"):
        t = pvtpp.load_tracker(tid)
        assert not t.runs_on_torch_device
        with pytest.raises(NotImplementedError, match="does not run on a torch device"):
            t.use_device("cuda")
    for pid in ("pvtpp-mv-onnx", "kf"):
        p = pvtpp.load_predictor(pid)
        assert not p.runs_on_torch_device
        with pytest.raises(NotImplementedError, match="does not run on a torch device"):
            p.use_device("cuda")


def test_a_learned_predictor_on_the_cpu_device_forecasts_as_before():
    seq = generate_sequence(2, AerialConfig(n_frames=8))
    tracker = pvtpp.load_tracker("siamrpn-tiny-v1")
    out = []
    for move in (False, True):
        p = pvtpp.load_predictor("pvtpp-mv")
        assert p.runs_on_torch_device
        if move:
            p.use_device("cpu")
        tracker.init(seq.frames[0], seq.boxes[0])
        p.reset(seq.boxes[0], 0)
        boxes = []
        for i in range(1, 8):
            o = tracker.track(seq.frames[i])
            f = tracker.features()
            p.update(
                TrackResult(i, o.box, o.score, i / 30, (i + 1.4) / 30), TrackerFeatures(f.template, f.search)
            )
            boxes += [_xywh(q.box) for q in p.predict([i + 2.0])]
        out.append(np.asarray(boxes))
    np.testing.assert_array_equal(out[0], out[1])
    assert str(p.device) == "cpu" and next(p.network.parameters()).device.type == "cpu"
