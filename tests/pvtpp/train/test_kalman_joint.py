"""KF‡ (``net.kind: kalman-joint``): the tracker's boxes as measurements, trained end to end."""

import numpy as np
import pytest
import torch

from pvtpp.data.synthetic import make_synthetic
from pvtpp.models.siamrpn import PRESETS, SiamRPN
from pvtpp.trackers.siamrpn import SiamRPNTracker
from pvtpp.train.actors import KalmanModule
from pvtpp.train.features import TrackerFeatureSource
from pvtpp.train.kalman_joint import JointKalmanActor
from pvtpp.train.sampling import SamplingConfig, TemporalSampler
from pvtpp.types import Box


@pytest.fixture(scope="module")
def shipped_setup():
    tracker = SiamRPNTracker.tiny()
    seqs = list(make_synthetic(n_sequences=2, n_frames=40, seed=5))
    sampler = TemporalSampler(
        [s.gt_xywh for s in seqs],
        SamplingConfig(num_targets=4, latency_frames=2, jitter_frames=1, input_noise=0.03, noise_crops=False),
    )
    return tracker, seqs, sampler


def test_measurements_are_the_trackers_own_boxes(shipped_setup):
    """The differentiable measurement of a search crop is the box ``SiamRPNTracker.track`` reports
    (before the image clip) for that frame from the previous box, with the sample's template."""
    tracker, seqs, sampler = shipped_setup
    src = TrackerFeatureSource(tracker.model, seqs, train_neck=False)
    actor = JointKalmanActor(KalmanModule(), src, tracker)
    batch = sampler.batch(np.random.default_rng(3), 2)
    with torch.no_grad():
        got = actor.measurements(batch).numpy()
    for i, s in enumerate(batch.samples):
        seq = seqs[s.sequence]
        for j, (prev, cur) in enumerate(zip(s.crop_boxes[:-1], s.input_frames[1:])):
            tracker.init(seq.frame(s.template_frame), Box(*seq.gt_xywh[s.template_frame]))
            tracker.center_pos = np.array([prev[0] + (prev[2] - 1) / 2, prev[1] + (prev[3] - 1) / 2])
            tracker.size = np.array(prev[2:], dtype=np.float64)
            want = tracker.track(seq.frame(cur)).unclipped_box.to_xywh()
            np.testing.assert_allclose(got[i, j], want, rtol=1e-4, atol=1e-3)


def test_trained_diagonals_lower_the_held_out_loss_and_gradients_reach_the_tracker(shipped_setup):
    """Trained on the tracker's measurements of 48 samples (60 Adam steps), KF‡'s diagonals lower its loss on 16
    held-out samples below the official filter's (q = 1, r = 10, p0 = 100); with the neck
    trainable the loss's gradient reaches it through the measurements (not the backbone)."""
    tracker, seqs, sampler = shipped_setup
    module = KalmanModule()
    actor = JointKalmanActor(module, TrackerFeatureSource(tracker.model, seqs, train_neck=False), tracker)
    batches = [sampler.batch(np.random.default_rng([7, i]), 8) for i in range(8)]
    with torch.no_grad():
        fed = [(b, actor.measurements(b)) for b in batches]
    train, held = fed[:6], fed[6:]

    def held_out():
        with torch.no_grad():
            return sum(actor.loss(b, m)[0].item() for b, m in held)

    before = held_out()
    opt = torch.optim.Adam(module.parameters(), lr=0.1)
    for step in range(60):
        b, m = train[step % len(train)]
        opt.zero_grad()
        actor.loss(b, m)[0].backward()
        opt.step()
    after = held_out()
    assert after < 0.985 * before, (before, after)  # measured 4.375 -> 4.244
    model = SiamRPN(PRESETS["siamrpn_tiny"]).eval()
    free = JointKalmanActor(KalmanModule(), TrackerFeatureSource(model, seqs, neck_lr=1e-4), tracker)
    free(sampler.batch(np.random.default_rng(0), 2))[0].backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.neck.parameters())
    assert all(p.grad is None for p in model.backbone.parameters())
