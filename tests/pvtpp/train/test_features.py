"""Visual training features from a SiamRPN model on synthetic frames (the tracker's own crops)."""

import numpy as np
import torch

from pvtpp.data.synthetic import make_synthetic
from pvtpp.models.predictors import JointPredictorNet
from pvtpp.models.siamrpn import PRESETS, SiamRPN
from pvtpp.trackers.siamrpn import get_subwindow
from pvtpp.train.actors import JointActor
from pvtpp.train.features import TrackerFeatureSource
from pvtpp.train.sampling import SamplingConfig, TemporalSampler


def test_tracker_features_shapes_crops_and_gradients():
    torch.manual_seed(0)
    model = SiamRPN(PRESETS["siamrpn_tiny"])
    seqs = list(make_synthetic(n_sequences=2, n_frames=40, seed=3))
    sampler = TemporalSampler([s.gt_xywh for s in seqs], SamplingConfig())
    src = TrackerFeatureSource(model, seqs, neck_lr=1e-4)
    batch = sampler.batch(np.random.default_rng(0), 2)
    # search crop i is centred on the previous sampled frame's ground truth, at the template's scale
    _, x = src.crops(batch)
    s = batch.samples[0]
    seq = seqs[s.sequence]
    px, py, pw, ph = seq.gt_xywh[s.input_frames[0]]
    pad = 0.5 * (pw + ph)
    side = np.sqrt((pw + pad) * (ph + pad)) * 255 / 127
    frame = seq.frame(s.input_frames[1])
    want = get_subwindow(
        frame, np.array([px + (pw - 1) / 2, py + (ph - 1) / 2]), 255, round(side), frame.mean((0, 1))
    )
    np.testing.assert_array_equal(x[0, 0], want[0])
    net = JointPredictorNet(dwconv_hd=8, hidden_1=16)
    loss, _ = JointActor(net, src)(batch)
    loss.backward()
    assert all(p.grad is None for p in model.backbone.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.neck.parameters())
    template, search = src.features(batch, torch.device("cpu"))
    assert template.shape == (2, 256, 7, 7) and search.shape == (2, 3, 256, 31, 31)
    (group,) = src.param_groups()
    assert group["lr"] == 1e-4 and len(group["params"]) == len(list(model.neck.parameters()))
