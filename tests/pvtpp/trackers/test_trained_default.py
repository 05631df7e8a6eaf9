"""The shipped default tracker follows a moving target on held-out synthetic sequences."""

import numpy as np
import pytest

import pvtpp
from pvtpp.data.aerial import AerialConfig, generate_sequence


def test_default_tracker_follows_a_moving_target_on_a_held_out_sequence():
    # seed 3 is outside the training seeds (those start at 1_000_000)
    seq = generate_sequence(3, AerialConfig(n_frames=60))
    assert seq.boxes[0].center_distance_px(seq.boxes[-1]) > 5  # the target moves in the image
    tracker = pvtpp.load_tracker("default")
    assert tracker.provides_features
    tracker.init(seq.frames[0], seq.boxes[0])
    ious = np.array([tracker.track(f).box.iou(g) for f, g in zip(seq.frames[1:], seq.boxes[1:])])
    assert (ious > 0.5).mean() > 0.5, ious.round(2)
    assert tuple(tracker.features().search.shape) == (1, 256, 31, 31)


def test_default_resolves_to_the_adaptive_tiny_tracker():
    from pvtpp.registries import TRACKERS

    # v1's network with its exemplar updated on confident frames (siamrpn-tiny-adaptive-v1)
    assert TRACKERS.resolve("default").target == TRACKERS.resolve("siamrpn-tiny-adaptive-v1").target
    assert (
        TRACKERS.resolve("default").shipped_weights() == TRACKERS.resolve("siamrpn-tiny-v1").shipped_weights()
    )
    # the bare name is the newest version (the renders-trained v2); the default is not it
    assert TRACKERS.resolve("siamrpn-tiny").id == "siamrpn-tiny-v2"
    assert TRACKERS.resolve("default").target != TRACKERS.resolve("siamrpn-tiny-v2").target


def test_a_search_centre_hint_finds_a_target_that_jumped_out_of_the_search_region():
    """The camera jerks 170 px between two frames: around its last box the tracker cannot see the
    target; centred on a pre-forecast of where it went (the 2021 PVT pre-forecaster) it can."""
    from pvtpp.types import Box

    seq = generate_sequence(3, AerialConfig(n_frames=6))
    shift = 170
    frame = np.roll(seq.frames[5], shift, axis=1)
    g = seq.boxes[5]
    truth = Box(g.x_px + shift, g.y_px, g.w_px, g.h_px)
    results = {}
    for hinted in (False, True):
        tracker = pvtpp.load_tracker("default")
        assert tracker.accepts_search_centre
        tracker.init(seq.frames[0], seq.boxes[0])
        for f in seq.frames[1:5]:
            tracker.track(f)
        if hinted:
            tracker.set_search_centre(truth.cx_px + 4.0, truth.cy_px - 3.0)  # a few px off, as a forecast is
        results[hinted] = tracker.track(frame).box.iou(truth)
    assert results[False] < 0.1 and results[True] > 0.5, results
    with pytest.raises(ValueError, match="not finite"):
        tracker.set_search_centre(float("nan"), 1.0)
    with pytest.raises(NotImplementedError, match="cannot move its search region"):
        pvtpp.load_tracker("opencv-mil").set_search_centre(1.0, 1.0)
