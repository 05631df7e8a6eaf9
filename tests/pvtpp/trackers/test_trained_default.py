"""The shipped default tracker follows a moving target on held-out synthetic sequences."""

import numpy as np
import pytest

import pvtpp
from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.trackers.siamrpn import DEFAULT_TINY_WEIGHTS


@pytest.mark.skipif(not DEFAULT_TINY_WEIGHTS.is_file(), reason="default weights not trained yet")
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


def test_default_resolves_to_the_tiny_tracker():
    from pvtpp.registries import TRACKERS

    assert TRACKERS.resolve("default").target == TRACKERS.resolve("siamrpn-tiny").target
    assert TRACKERS.resolve("siamrpn-tiny").id == "siamrpn-tiny-v1"
