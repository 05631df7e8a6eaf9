"""How learned predictors take motions from tracker outputs: the official tracker's pre-clip deltas
and frame-0 centre x + (w - 1) / 2, or the project's convention (the shipped weights)."""

import math

import numpy as np
import pytest
import torch

from pvtpp.predictors.learned import DEFAULT_MOTION_CHECKPOINT, MotionPredictor
from pvtpp.predictors.loading import CheckpointError, load_predictor, read_predictor_checkpoint
from pvtpp.predictors.motion_factor import box_motion
from pvtpp.types import Box, PredictionSource, TrackResult
from tests.pvtpp.predictors.test_schedule import _Fixed

# frame 0: the init box; frame 4 is clipped by the tracker: centre x 133 -> 130 (the image's
# edge), height 8 -> 10 (the minimum size)
INIT = Box(100, 100, 40, 20)
OUTPUTS = [
    (2, Box(104, 99, 42, 20), None),
    (4, Box(130 - 22, 107.5 - 5, 44, 10), Box(133 - 22, 107.5 - 4, 44, 8)),
    (5, Box(112, 98, 45, 22), None),
]


def _fed(convention):
    net = _Fixed()
    p = MotionPredictor(network=net, motion_convention=convention)
    p.reset(INIT, 0)
    for f, box, unclipped in OUTPUTS:
        p.update(TrackResult(f, box, 1.0, f / 30, f / 30, unclipped))
    return p, net


def test_official_motions_by_hand():
    p, net = _fed("official")
    (f6,) = p.predict([6])
    # the official tracker's states: frame 0 (119.5, 109.5, 40, 20) (x + (w-1)/2), then the clipped
    # outputs (125, 109, 42, 20), (130, 107.5, 44, 10); each delta is the pre-clip step over
    # last = clipped size - (pre-clip size - previous size)
    want = np.array(
        [
            [5.5 / 40, -0.5 / 20, math.log(42 / 40), 0.0],
            [8 / 42, -1.5 / 22, math.log(44 / 42), math.log(10 / 22)],
            [4.5 / 44, 1.5 / 10, math.log(45 / 44), math.log(22 / 10)],
        ]
    )
    gaps = np.array([2.0, 2.0, 1.0])[:, None]
    np.testing.assert_allclose(net.seen[-1][0].numpy(), np.hstack([want, want / gaps]), rtol=1e-6)
    scale = np.abs(want / gaps).mean(axis=0)
    m = np.array([1.0, -1.0, 0.5, 0.0]) * scale
    cx, cy, w, h = 134.5, 109.0, 45.0, 22.0
    expect = (cx + m[0] * w, cy + m[1] * h, w * math.exp(m[2]), h)
    assert f6.source == PredictionSource.PREDICTOR
    np.testing.assert_allclose(f6.box.to_center(), expect, rtol=1e-6)


def test_project_motions_are_those_of_the_output_boxes():
    p, net = _fed("project")
    p.predict([6])
    centres = np.array([b.to_center() for b in [INIT] + [o[1] for o in OUTPUTS]])
    m = box_motion(centres[:-1], centres[1:])
    np.testing.assert_allclose(net.seen[-1][0, :, :4].numpy(), m, rtol=1e-6)
    # the two differ in the first motion (frame-0 centre) and the clipped one only
    official, _ = _fed("official")
    x_off, _ = official.motion_array()
    x_proj, _ = p.motion_array()
    assert not np.allclose(x_off[0, :4], x_proj[0, :4]) and not np.allclose(x_off[1, :4], x_proj[1, :4])
    np.testing.assert_allclose(x_off[2], x_proj[2], rtol=1e-6)


def test_without_clipping_official_motions_differ_only_by_the_frame0_centre():
    p, _ = _fed("official")
    p.reset(INIT, 0)
    for f, box, _unclipped in OUTPUTS:
        p.update(TrackResult(f, box, 1.0, f / 30, f / 30, box))
    centres = np.array([b.to_center() for b in [INIT] + [o[1] for o in OUTPUTS]])
    centres[0, :2] -= 0.5
    x, _ = p.motion_array()
    np.testing.assert_allclose(x[:, :4], box_motion(centres[:-1], centres[1:]), rtol=1e-6)


def test_checkpoints_record_their_convention(tmp_path):
    # the shipped weights predate the field: the project convention, so their numbers stay
    assert read_predictor_checkpoint(DEFAULT_MOTION_CHECKPOINT).motion_convention == "project"
    assert MotionPredictor().motion_convention == "project"
    assert load_predictor("pvtpp-m").motion_convention == "project"
    assert load_predictor(str(DEFAULT_MOTION_CHECKPOINT)).motion_convention == "project"
    # a network without a checkpoint, and an official release (a bare state_dict), are official
    assert MotionPredictor(network=_Fixed()).motion_convention == "official"
    net = MotionPredictor().network
    bare = tmp_path / "official.pth"
    torch.save({"state_dict": {f"predictor.{k}": v for k, v in net.state_dict().items()}}, bare)
    assert load_predictor(str(bare)).motion_convention == "official"
    # a new training writes official
    from pvtpp.config import from_dict
    from pvtpp.train.config import TrainConfig
    from pvtpp.train.run import train

    raw = {
        "net": {"kind": "motion", "hidden_1": 8, "hidden_2": 8, "hidden_3": 8},
        "data": {"synthetic": {"n_sequences": 2, "n_frames": 40}},
        "sampling": {"samples_per_epoch": 8},
        "optim": {"epochs": 1, "batch_size": 8},
    }
    out = train(from_dict(TrainConfig, raw), tmp_path / "pm.pt", progress=False)
    assert torch.load(out, weights_only=True)["motion_convention"] == "official"
    assert load_predictor(str(out)).motion_convention == "official"
    assert MotionPredictor(checkpoint=out).motion_convention == "official"
    # an explicit choice wins; an unknown one is refused
    assert MotionPredictor(checkpoint=out, motion_convention="project").motion_convention == "project"
    with pytest.raises(ValueError, match="motion_convention"):
        MotionPredictor(network=_Fixed(), motion_convention="pysot")
    ckpt = torch.load(out, weights_only=True)
    ckpt["motion_convention"] = "pysot"
    torch.save(ckpt, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="motion_convention"):
        read_predictor_checkpoint(tmp_path / "bad.pt")


def test_siamrpn_reports_its_pre_clip_box():
    from pvtpp.trackers.siamrpn import SiamRPNTracker

    tracker = SiamRPNTracker.tiny()
    frame = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    tracker.init(frame, Box(70, 50, 4, 4))  # smaller than the tracker's 10 px minimum
    out = tracker.track(frame)
    assert out.box.w_px == 10.0 and out.box.h_px == 10.0
    assert out.unclipped_box is not None and out.unclipped_box.w_px < 10.0
    assert out.unclipped_box.cx_px == pytest.approx(out.box.cx_px, abs=1e-9)


def test_bench_runner_passes_the_pre_clip_box_to_the_predictor():
    from pvtpp.bench.latency import LatencyProfile, LatencySpec
    from pvtpp.bench.runner import EmulatedTiming, OnlineRunner, RunConfig, tracker_factory_for
    from pvtpp.data.base import Sequence
    from pvtpp.predictors.none import NoPredictor
    from pvtpp.trackers.gt_noise import GtNoiseConfig
    from pvtpp.types import TrackerOutput

    class Clipping:
        """The gt-noise tracker with a pre-clip box 2 px to the right of each output."""

        def __init__(self, inner):
            self.inner = inner

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def track(self, frame):
            out = self.inner.track(frame)
            b = out.box
            return TrackerOutput(b, out.score, Box(b.x_px + 2, b.y_px, b.w_px, b.h_px))

    class Recording(NoPredictor):
        def update(self, result, features=None):
            seen.append((result.box, result.unclipped_box))
            super().update(result, features)

    seen = []
    exact = GtNoiseConfig(center_noise=0, size_noise=0, drift=0)
    inner = tracker_factory_for("gt-noise", exact)
    profile = LatencyProfile(
        id="t", init=None, track=LatencySpec.fixed(40.0), predictor=LatencySpec.fixed(0.0)
    )
    runner = OnlineRunner(
        lambda seq, seed: Clipping(inner(seq, seed)),
        EmulatedTiming(profile),
        lambda fps: Recording(fps),
        RunConfig(),
    )
    gt = np.array([[10.0 + 3 * i, 20.0, 30.0, 40.0] for i in range(12)])
    runner.run_sequence(Sequence("lin", gt))
    assert seen and all(u is not None and u.x_px == b.x_px + 2 for b, u in seen)
