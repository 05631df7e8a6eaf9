"""Learned-predictor schedule, motion-factor box conversion and input checks (with a known network)."""

import math

import numpy as np
import pytest
import torch
from torch import nn

from pvtpp.models.predictors import JointPredictorNet, VisualPredictorNet
from pvtpp.predictors.base import official_target_offsets
from pvtpp.predictors.learned import JointPredictor, MotionPredictor, ScheduleConfig, VisualPredictor
from pvtpp.predictors.motion_factor import apply_motion, box_motion, motion_input, motion_scale
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import Box, PredictionSource, TrackResult


class _Fixed(nn.Module):
    """A network whose raw output is known: head n outputs [n, -n, 0.5 n, 0] for every input."""

    def __init__(self, n=3, k=3):
        super().__init__()
        self.num_output, self.num_input = n, k
        self.seen = []

    def forward(self, motion):
        self.seen.append(motion.clone())
        n = torch.arange(1, self.num_output + 1, dtype=torch.float32)
        return torch.stack([n, -n, 0.5 * n, 0 * n], dim=1).unsqueeze(0).expand(motion.shape[0], -1, -1)


BOXES = [(100, 100, 40, 20), (104, 99, 42, 20), (110, 97, 44, 21), (112, 98, 45, 22)]
FRAMES = [0, 2, 4, 5]


def _fed(net, schedule=None, boxes=BOXES, frames=FRAMES, last_done_frame=None, convention="project"):
    """Fed the outputs of ``frames``, each done when its frame is shown, the last one when frame
    ``last_done_frame`` is shown (default: its own); motions in the ``project`` convention (every
    centre ``x + w / 2``) unless told (the official one: tests/pvtpp/predictors/test_motion_convention.py)."""
    p = MotionPredictor(network=net, schedule=schedule, motion_convention=convention)
    p.reset(Box(*boxes[0]), frames[0])
    for f, b in zip(frames[1:], boxes[1:]):
        done = f if f != frames[-1] or last_done_frame is None else last_done_frame
        p.update(TrackResult(f, Box(*b), 1.0, f / 30, done / 30))
    return p


def test_motion_factor_conversion_matches_the_paper():
    net = _Fixed()
    p = _fed(net)
    out = p.predict([6, 7, 8])
    centers = np.array([Box(*b).to_center() for b in BOXES])
    m = box_motion(centers[:-1], centers[1:])
    gaps = np.diff(FRAMES)
    # the network saw [m, m / gap]
    np.testing.assert_allclose(net.seen[0][0].numpy(), motion_input(m, gaps), rtol=1e-6)
    scale = np.abs(m / gaps[:, None]).mean(axis=0)
    np.testing.assert_allclose(scale, motion_scale(m, gaps))
    for n, pred in enumerate(out, 1):
        raw = np.array([n, -n, 0.5 * n, 0.0])
        cx, cy, w, h = centers[-1]
        mm = raw * scale
        want = (cx + mm[0] * w, cy + mm[1] * h, w * math.exp(mm[2]), h * math.exp(mm[3]))
        np.testing.assert_allclose(pred.box.to_center(), want, rtol=1e-9)
        assert pred.source == PredictionSource.PREDICTOR and pred.based_on_frame == 5


def test_fractional_offsets_interpolate_between_heads():
    p = _fed(_Fixed())
    a, b, mid, half = p.predict([6, 7, 6.5, 5.5])
    np.testing.assert_allclose(mid.box.cx_px, (a.box.cx_px + b.box.cx_px) / 2)
    base = Box(*BOXES[-1])
    np.testing.assert_allclose(half.box.cx_px, (base.cx_px + a.box.cx_px) / 2)
    assert p.predict_at_time(6 / 30).box == a.box


def test_schedule_fallbacks():
    # fewer motions than min_motions: the latest tracker box
    p = _fed(_Fixed(), boxes=BOXES[:3], frames=FRAMES[:3])
    (q,) = p.predict([5])
    assert q.source == PredictionSource.TRACKER and q.box == Box(*BOXES[2])
    # the gap to the frame processed next (the newest when the latest output was done): at the
    # limit (N - 1 = 2) it is bridged, a larger one is not
    p = _fed(_Fixed(), frames=[0, 1, 2, 4], last_done_frame=6)
    assert p.gap_frames() == 2 and p.predict([6])[0].source == PredictionSource.PREDICTOR
    p = _fed(_Fixed(), frames=[0, 1, 2, 4], last_done_frame=7)
    assert p.gap_frames() == 3 and p.predict([7])[0].source == PredictionSource.TRACKER
    p = _fed(_Fixed(), ScheduleConfig(max_gap_frames=3), frames=[0, 1, 2, 4], last_done_frame=7)
    assert p.predict([7])[0].source == PredictionSource.PREDICTOR
    # offsets beyond N (or the configured maximum), or not after the latest frame
    p = _fed(_Fixed(), ScheduleConfig(max_offset_frames=2))
    srcs = [q.source for q in p.predict([4, 5, 6, 7, 8, 9])]
    assert (
        srcs
        == [PredictionSource.TRACKER] * 2 + [PredictionSource.PREDICTOR] * 2 + [PredictionSource.TRACKER] * 2
    )
    # before any update: the init box
    p = MotionPredictor(network=_Fixed())
    p.reset(Box(1, 2, 3, 4))
    assert p.predict([1])[0].source == PredictionSource.INIT


def test_padding_rules_with_few_motions():
    net = _Fixed()
    p = _fed(net, ScheduleConfig(min_motions=1), boxes=BOXES[:2], frames=FRAMES[:2])
    p.predict([3])
    x = net.seen[-1][0].numpy()
    np.testing.assert_allclose(x[0], x[2])  # replicated earliest
    net2 = _Fixed()
    p = _fed(net2, ScheduleConfig(min_motions=1, pad="zeros"), boxes=BOXES[:2], frames=FRAMES[:2])
    p.predict([3])
    x2 = net2.seen[-1][0].numpy()
    assert np.all(x2[:2] == 0) and np.any(x2[2] != 0)


def test_bad_inputs_are_rejected():
    p = _fed(_Fixed())
    with pytest.raises(ValueError, match="tracker box of frame 9"):
        p.update(TrackResult(9, Box(math.nan, 0, 1, 1), 1.0, 0.3, 0.3))
    with pytest.raises(ValueError, match="not after the latest frame 5"):
        p.update(TrackResult(5, Box(1, 1, 1, 1), 1.0, 0.3, 0.3))
    with pytest.raises(ValueError, match="min_motions"):
        ScheduleConfig(min_motions=0)
    with pytest.raises(ValueError, match="frame gaps must be positive"):
        motion_input(np.zeros((2, 4)), np.array([1, 0]))


def test_visual_predictors_need_features():
    vis = VisualPredictor(network=VisualPredictorNet(dwconv_id=8, dwconv_hd=8))
    vis.reset(Box(10, 10, 20, 20))
    with pytest.raises(ValueError, match="needs the tracker's template and search features"):
        vis.update(TrackResult(1, Box(11, 10, 20, 20), 1.0, 0, 0.03))
    bad = TrackerFeatures(template=torch.full((1, 8, 7, 7), math.nan), search=torch.zeros(1, 8, 31, 31))
    with pytest.raises(ValueError, match="NaN"):
        vis.update(TrackResult(1, Box(11, 10, 20, 20), 1.0, 0, 0.03), bad)
    wrong = TrackerFeatures(template=torch.zeros(8, 7), search=torch.zeros(1, 8, 31, 31))
    with pytest.raises(ValueError, match="expected a"):
        vis.update(TrackResult(1, Box(11, 10, 20, 20), 1.0, 0, 0.03), wrong)


def test_joint_predictor_runs_on_tracker_feature_shapes():
    torch.manual_seed(0)
    net = JointPredictorNet().eval()
    p = JointPredictor(network=net)
    p.reset(Box(100, 100, 40, 40), 0, (640, 480))
    template = torch.randn(1, 256, 7, 7)
    for f in range(1, 5):
        feats = TrackerFeatures(template=template if f == 1 else None, search=torch.randn(1, 256, 31, 31))
        p.update(TrackResult(f, Box(100 + 2 * f, 100, 40, 40), 1.0, f / 30, f / 30), feats)
    out = p.predict([5, 6, 7])
    assert [q.source for q in out] == [PredictionSource.PREDICTOR] * 3
    # the same numbers as calling the network directly
    x, scale = p.motion_array()
    search = torch.stack(list(p._search)).unsqueeze(0)
    with torch.no_grad():
        raw = net(torch.from_numpy(x)[None], template, search)[0].double().numpy()
    want = apply_motion(np.array(Box(108, 100, 40, 40).to_center()), raw[0] * scale)
    np.testing.assert_allclose(out[0].box.to_center(), want, rtol=1e-6)


def test_official_target_offsets():
    assert official_target_offsets(1, 3) == [1, 2, 3]
    assert official_target_offsets(2, 3) == [2, 3]
    assert official_target_offsets(3, 3) == []
    assert official_target_offsets(2, 12) == [2, 3, 4, 5, 6]


def test_gap_is_the_official_gap_to_the_frame_processed_next():
    # official onboard/test_rt_f.py: with frames 0, 2, 4, 7 tracked and frame 8 grabbed next, the
    # gap is 8 - 7 = 1 < 3: the predictor forecasts (the last step's gap, 7 - 4 = 3, does not matter)
    p = _fed(_Fixed(), boxes=BOXES, frames=[0, 2, 4, 7], last_done_frame=8)
    assert p.next_frame() == 8 and p.gap_frames() == 1
    assert [q.source for q in p.predict([8, 9, 10])] == [PredictionSource.PREDICTOR] * 3
    # a tracker faster than the frame rate waits for the next frame: gap 1
    p = _fed(_Fixed(), boxes=BOXES, frames=[0, 2, 4, 7], last_done_frame=7.4)
    assert p.next_frame() == 8
    # the output of 7 done when frame 10 is shown: the tracker grabs 10, gap 3: not bridged
    p = _fed(_Fixed(), boxes=BOXES, frames=[0, 2, 4, 7], last_done_frame=10)
    assert [q.source for q in p.predict([10, 11])] == [PredictionSource.TRACKER] * 2


def test_official_targets_schedule():
    # targets="official": only the offsets gap … min(2·gap + 2, N) from the latest frame get a
    # forecast; with N = 3 and the frame processed next 2 after the latest (5 -> 7): offsets 2, 3
    p = _fed(_Fixed(), ScheduleConfig(targets="official"), last_done_frame=7)
    assert official_target_offsets(p.gap_frames(), 3) == [2, 3]
    srcs = [q.source for q in p.predict([6, 7, 7.5, 8, 9])]
    P, T = PredictionSource.PREDICTOR, PredictionSource.TRACKER
    assert srcs == [T, P, P, P, T]
    # the default ("heads") forecasts offset 1 too
    p = _fed(_Fixed(), last_done_frame=7)
    assert [q.source for q in p.predict([6, 7, 8, 9])] == [P, P, P, T]
    with pytest.raises(ValueError, match="targets"):
        ScheduleConfig(targets="some")
