import numpy as np
import pytest

from pvtpp.registries import TRACKERS
from pvtpp.trackers.gt_noise import GtNoiseConfig, GtNoiseTracker
from pvtpp.types import Box

GT = np.array([[10.0 + 2 * i, 20.0, 30.0, 40.0] for i in range(50)])


def _run(tracker, frames):
    tracker.set_frame_index(0)
    tracker.init(None, Box.from_xywh(GT[0]))
    out = []
    for f in frames:
        tracker.set_frame_index(f)
        out.append(tracker.track(None))
    return out


def test_zero_noise_is_the_ground_truth():
    t = TRACKERS.load("gt-noise")(GT, GtNoiseConfig(center_noise=0, size_noise=0, drift=0))
    out = _run(t, [1, 5, 9])
    assert [o.box.to_xywh() for o in out] == [tuple(GT[i]) for i in (1, 5, 9)]
    assert all(o.score == 1.0 for o in out)


def test_noise_is_seeded_per_frame_and_bounded():
    cfg = GtNoiseConfig(center_noise=0.05, size_noise=0.05, drift=0.0, seed=3)
    a = _run(GtNoiseTracker(GT, cfg), [1, 2, 3, 4])
    b = _run(GtNoiseTracker(GT, cfg), [1, 2, 3, 4])
    c = _run(
        GtNoiseTracker(GT, GtNoiseConfig(center_noise=0.05, size_noise=0.05, drift=0.0, seed=4)), [1, 2, 3, 4]
    )
    assert [o.box for o in a] == [o.box for o in b]
    assert a[0].box != c[0].box
    # without drift the noise of a frame does not depend on which frames were skipped
    d = _run(GtNoiseTracker(GT, cfg), [2, 4])
    assert d[1].box == a[3].box
    ious = [o.box.iou(Box.from_xywh(GT[i])) for o, i in zip(a, [1, 2, 3, 4])]
    assert 0.6 < min(ious) < 1.0


def test_scale_error_and_drift():
    t = GtNoiseTracker(GT, GtNoiseConfig(center_noise=0, size_noise=0, drift=0, scale_error=1.5))
    box = _run(t, [3])[0].box
    assert box.w_px == pytest.approx(45.0) and box.cx_px == pytest.approx(GT[3, 0] + 15.0)
    drifting = _run(GtNoiseTracker(GT, GtNoiseConfig(center_noise=0, size_noise=0, drift=0.05)), range(1, 50))
    err = [abs(o.box.cx_px - (GT[i, 0] + 15)) for o, i in zip(drifting, range(1, 50))]
    assert max(err) > 1.0


def test_dropouts_freeze_the_box_with_zero_score():
    t = GtNoiseTracker(
        GT, GtNoiseConfig(center_noise=0, size_noise=0, drift=0, dropout_prob=1.0, dropout_frames=3)
    )
    out = _run(t, [1, 2, 3, 4, 5])
    assert all(o.score == 0.0 for o in out)
    assert all(o.box == Box.from_xywh(GT[0]) for o in out)


def test_invalid_gt_frame_and_contract_errors():
    gt = GT.copy()
    gt[2] = np.nan
    t = GtNoiseTracker(gt, GtNoiseConfig(center_noise=0, size_noise=0, drift=0))
    out = _run(t, [1, 2])
    assert out[1].score == 0.0 and out[1].box == out[0].box
    t.set_frame_index(2)
    with pytest.raises(ValueError, match="not after"):
        t.track(None)
    with pytest.raises(ValueError, match="dropout_prob"):
        GtNoiseConfig(dropout_prob=2)
    cb = GtNoiseTracker(lambda i: Box(i, 0, 5, 5), GtNoiseConfig(center_noise=0, size_noise=0, drift=0))
    cb.set_frame_index(0)
    cb.init(None, Box(0, 0, 5, 5))
    cb.set_frame_index(7)
    assert cb.track(None).box.x_px == 7


def test_without_side_channel_frames_are_consecutive_and_without_gt_it_holds(tmp_path):
    t = GtNoiseTracker(GT, GtNoiseConfig(center_noise=0, size_noise=0, drift=0))
    t.init(None, Box.from_xywh(GT[0]))
    assert [t.track(None).box.x_px for _ in range(3)] == [GT[1, 0], GT[2, 0], GT[3, 0]]
    (tmp_path / "noise.yaml").write_text("center_noise: 0.0\nsize_noise: 0.0\ndrift: 0.0\nscale_error: 2.0\n")
    blind = TRACKERS.load("gt-noise")(checkpoint=tmp_path / "noise.yaml")
    assert blind.config.scale_error == 2.0
    blind.init(None, Box(5, 5, 10, 10))
    out = blind.track(None)
    assert out.box == Box(5, 5, 10, 10) and out.score == 0.0


def test_redetect_offers_the_visible_target_anywhere_and_nothing_while_it_is_hidden():
    hidden = {4, 5}

    def truth(i):
        return None if i in hidden else Box.from_xywh(GT[i])

    t = GtNoiseTracker(truth, GtNoiseConfig(center_noise=0, size_noise=0, drift=0))
    assert t.can_redetect
    _run(t, [1, 2, 3])
    far = Box.from_xywh([500.0, 400.0, 10.0, 10.0])  # the oracle searches the whole frame
    t.set_frame_index(4)
    assert t.redetect(None, far, 0.0) == []
    t.set_frame_index(6)
    (c,) = t.redetect(None, far, 0.0)
    assert c.box.to_xywh() == tuple(GT[6]) and c.score == 1.0
    # the track is not moved by a re-detection, and a later frame can still be tracked
    t.set_frame_index(7)
    assert t.track(None).box.to_xywh() == tuple(GT[7])


def test_redetect_keeps_the_noise_model_and_sees_nothing_in_a_dropout():
    cfg = GtNoiseConfig(center_noise=0.05, size_noise=0.05, drift=0.0, seed=2)
    a, b = GtNoiseTracker(GT, cfg), GtNoiseTracker(GT, cfg)
    _run(a, [1])
    _run(b, [1])
    a.set_frame_index(3)
    b.set_frame_index(3)
    # without drift a re-detection's box is the track's box of the same frame
    assert a.redetect(None, Box.from_xywh(GT[0]), 1.0)[0].box == b.track(None).box
    lost = GtNoiseTracker(GT, GtNoiseConfig(dropout_prob=1.0, dropout_frames=1))
    _run(lost, [1])
    for f in (2, 3, 4):  # every searched frame starts a dropout of its own: never found
        lost.set_frame_index(f)
        assert lost.redetect(None, Box.from_xywh(GT[0]), 1.0) == []
