"""Joint training as the official code does it: the auxiliary loss over all k search frames, its
label in agreement with the crops under input noise, and the neck / head BatchNorm in train mode."""

import copy

import numpy as np
import pytest
import torch

from pvtpp.data.synthetic import make_synthetic
from pvtpp.models.predictors import VisualPredictorNet
from pvtpp.predictors.motion_factor import box_motion
from pvtpp.trackers.siamrpn import get_subwindow
from pvtpp.train.actors import VisualActor, l1_sum_mean
from pvtpp.train.features import TrackerFeatureSource
from pvtpp.train.sampling import SamplingConfig, TemporalSampler, xywh_to_center
from tests.pvtpp.train.trainers import quiet_trainer


class _FixedFeatures:
    """The same template / search tensors for every call (so a test can recompute the loss)."""

    encoded = False

    def __init__(self, b: int, k: int, c: int = 256, seed: int = 0) -> None:
        g = torch.Generator().manual_seed(seed)
        self.template = torch.randn(b, c, 7, 7, generator=g)
        self.search = torch.randn(b, k, c, 31, 31, generator=g)

    def features(self, batch, device):
        return self.template, self.search

    def param_groups(self):
        return []

    def tracker_loss(self, batch):
        return None

    def modules(self):
        return []


def _seqs(n_seq=3, n_frames=40, seed=3):
    return list(make_synthetic(n_sequences=n_seq, n_frames=n_frames, seed=seed))


def test_auxiliary_loss_averages_over_all_k_search_frames():
    seqs = _seqs()
    sampler = TemporalSampler([s.gt_xywh for s in seqs], SamplingConfig())
    batch = sampler.batch(np.random.default_rng(4), 5)
    # without input noise the auxiliary label is the input motion itself (the official label)
    np.testing.assert_array_equal(batch.aux_target, batch.motion[:, :, :4])
    torch.manual_seed(0)
    net = VisualPredictorNet(dwconv_hd=8, hidden_2=16, hidden_3=16).eval()
    feats = _FixedFeatures(5, 3)
    _, stats = VisualActor(net, feats)(batch)
    label = torch.from_numpy(batch.motion[:, :, :4])
    with torch.no_grad():
        per_frame = [
            float(l1_sum_mean(net.auxiliary(feats.template, feats.search[:, j]), label[:, j]))
            for j in range(3)
        ]
    assert stats["aux"] == pytest.approx(np.mean(per_frame), rel=1e-6)
    # the frames differ, so the latest frame alone is not the mean
    assert abs(per_frame[-1] - np.mean(per_frame)) > 1e-3 * np.mean(per_frame)


def test_with_input_noise_the_crops_and_the_auxiliary_label_agree():
    seqs = _seqs()
    cfg = SamplingConfig(input_noise=0.05, input_noise_prob=1.0)
    sampler = TemporalSampler([s.gt_xywh for s in seqs], cfg)
    batch = sampler.batch(np.random.default_rng(5), 2)
    s = batch.samples[1]
    gt = seqs[s.sequence].gt_xywh
    truth = xywh_to_center(gt[list(s.input_frames)])
    noised = xywh_to_center(s.input_boxes)
    assert not np.allclose(noised, truth)
    # the label of frame j: from the noised input box j-1 (the crop's centre) to frame j's truth
    np.testing.assert_allclose(s.aux_target, box_motion(noised[:-1], truth[1:]), rtol=1e-12)
    assert not np.allclose(s.aux_target, s.motion[:, :4])
    src = TrackerFeatureSource(_tiny_model(), seqs)
    _, x = src.crops(batch)
    px, py, pw, ph = s.input_boxes[1]
    pad = 0.5 * (pw + ph)
    side = round(np.sqrt((pw + pad) * (ph + pad)) * 255 / 127)
    frame = seqs[s.sequence].frame(s.input_frames[2])
    want = get_subwindow(
        frame, np.array([px + (pw - 1) / 2, py + (ph - 1) / 2]), 255, side, frame.mean((0, 1))
    )
    np.testing.assert_array_equal(x[1, 1], want[0])
    # the RPN's box in that crop is the label's motion in crop pixels
    boxes = src.search_boxes(batch)
    k = side / 255
    np.testing.assert_allclose((boxes[1, 1, :2] - 127) * k / [pw, ph], s.aux_target[1, :2], rtol=1e-9)


_TINY = None


def _tiny_model():
    global _TINY
    if _TINY is None:
        from pvtpp.trackers.siamrpn import SiamRPNTracker

        _TINY = SiamRPNTracker.tiny().model
    return copy.deepcopy(_TINY)


def _running(module):
    return {k: v.detach().clone() for k, v in module.state_dict().items() if "running" in k}


def test_joint_training_updates_neck_and_head_batchnorm_but_not_the_backbones():
    seqs = _seqs()
    sampler = TemporalSampler([s.gt_xywh for s in seqs], SamplingConfig())
    model = _tiny_model().eval()
    src = TrackerFeatureSource(model, seqs, neck_lr=1e-3, head_lr=1e-3, rpn_weights=(1.0, 1.2))
    torch.manual_seed(0)
    net = VisualPredictorNet(dwconv_hd=8, hidden_2=16, hidden_3=16)
    actor = VisualActor(net, src)
    assert actor.modules() == [net, model.neck, model.rpn_head]
    before = {name: _running(getattr(model, name)) for name in ("backbone", "neck", "rpn_head")}
    assert all(before.values())
    trainer = quiet_trainer(
        actor, [{"params": list(net.parameters()), "lr": 1e-3}, *src.param_groups()], sampler, batch_size=2
    )
    trainer.run_epoch(0)
    for name in ("neck", "rpn_head"):
        after = _running(getattr(model, name))
        changed = [k for k, v in after.items() if not torch.equal(v, before[name][k])]
        assert changed, f"{name}: no BatchNorm running statistic changed"
    for k, v in _running(model.backbone).items():
        assert torch.equal(v, before["backbone"][k]), f"backbone {k} changed"
    # after the epoch everything is back in eval mode
    assert not model.training and not any(m.training for m in model.modules())
    # a frozen tracker (no neck training, no RPN loss) trains nothing of it
    frozen = TrackerFeatureSource(_tiny_model(), seqs, train_neck=False)
    assert VisualActor(net, frozen).modules() == [net]
