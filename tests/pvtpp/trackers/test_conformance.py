"""The same contract check over every registered tracker (Gymnasium ``check_env`` style)."""

import math

import numpy as np
import pytest

from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.registries import TRACKERS
from pvtpp.trackers import Tracker, load_tracker
from pvtpp.trackers.opencv import TrackerUnavailableError
from pvtpp.types import TrackerOutput

N_FRAMES = 8


@pytest.fixture(scope="module")
def seq():
    return generate_sequence(21, AerialConfig(n_frames=N_FRAMES))


def _build(tid, seq):
    import torch

    from pvtpp.registries import TRACKERS

    torch.manual_seed(0)  # untrained pysot ids (no checkpoint) are randomly initialised
    kw = {}
    if getattr(TRACKERS.load(tid), "needs_ground_truth", False):  # oracle trackers (gt-noise)
        kw["ground_truth"] = np.array([b.to_xywh() for b in seq.boxes])
    try:
        return load_tracker(tid, **kw)
    except TrackerUnavailableError as exc:
        pytest.skip(str(exc))


def _run(tracker, seq):
    indexed = getattr(tracker, "needs_frame_index", False)
    if indexed:
        tracker.set_frame_index(0)
    tracker.init(seq.frames[0], seq.boxes[0])
    outs = []
    for i, f in enumerate(seq.frames[1:], start=1):
        if indexed:
            tracker.set_frame_index(i)
        outs.append(tracker.track(f))
    return outs


@pytest.mark.parametrize("tid", TRACKERS.ids())
def test_tracker_conformance(tid, seq):
    tracker = _build(tid, seq)
    assert isinstance(tracker, Tracker)
    h, w = seq.frames[0].shape[:2]
    outs = _run(tracker, seq)
    assert len(outs) == N_FRAMES - 1
    for i, out in enumerate(outs, start=1):
        assert isinstance(out, TrackerOutput), (tid, i)
        b = out.box
        assert b.is_valid(), (tid, i, b)
        assert math.isfinite(out.score), (tid, i)
        # sane bounds: the box overlaps the image and is not larger than twice the image
        assert -b.w_px < b.x_px < w and -b.h_px < b.y_px < h, (tid, i, b)
        assert b.w_px <= 2 * w and b.h_px <= 2 * h, (tid, i, b)
    feats = tracker.features()
    if tracker.provides_features:
        assert tuple(feats.template.shape)[-2:] == (7, 7) and tuple(feats.search.shape)[-2:] == (31, 31)
        assert feats.template.shape[1] == feats.search.shape[1]
    else:
        assert feats is None
    # determinism: a fresh tracker on the same input gives the same boxes
    again = _run(_build(tid, seq), seq)
    if tracker.deterministic:
        assert [o.box for o in again] == [o.box for o in outs]
        assert [o.score for o in again] == [o.score for o in outs]
    else:  # declared non-deterministic (OpenCV MIL): runs must still agree closely
        assert np.mean([a.box.iou(o.box) for a, o in zip(again, outs)]) > 0.5


def test_unknown_tracker_id_lists_known_ids():
    with pytest.raises(KeyError, match="siamrpn-tiny-v1"):
        load_tracker("siamrpn-tinny")


def test_frames_are_not_modified(seq):
    tracker = _build("opencv-mil", seq)
    frames = [f.copy() for f in seq.frames]
    _run(tracker, seq)
    assert all(np.array_equal(a, b) for a, b in zip(frames, seq.frames))
