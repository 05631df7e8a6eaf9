"""Joint training with the tracker: the RPN losses (pysot anchor targets) next to the predictor's."""

import numpy as np
import pytest
import torch

from pvtpp.data.synthetic import make_synthetic
from pvtpp.models.predictors import JointPredictorNet, VisualPredictorNet
from pvtpp.train.actors import JointActor, VisualActor
from pvtpp.train.features import TrackerFeatureSource
from pvtpp.train.sampling import SamplingConfig, TemporalSampler
from tests.pvtpp.train.trainers import quiet_trainer


@pytest.fixture(scope="module")
def tiny_model():
    from pvtpp.trackers.siamrpn import SiamRPNTracker

    return SiamRPNTracker.tiny().model


def _data(n_seq=3, n_frames=40, seed=3):
    seqs = list(make_synthetic(n_sequences=n_seq, n_frames=n_frames, seed=seed))
    return seqs, TemporalSampler([s.gt_xywh for s in seqs], SamplingConfig())


def _state(module):
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def test_search_boxes_are_the_current_ground_truth_in_crop_pixels(tiny_model):
    seqs, sampler = _data()
    src = TrackerFeatureSource(tiny_model, seqs, rpn_weights=(1.0, 1.2))
    batch = sampler.batch(np.random.default_rng(1), 2)
    boxes = src.search_boxes(batch)
    s = batch.samples[1]
    gt = seqs[s.sequence].gt_xywh
    px, py, pw, ph = gt[s.input_frames[1]]
    cx, cy, w, h = gt[s.input_frames[2]]
    pad = 0.5 * (pw + ph)
    side = round(np.sqrt((pw + pad) * (ph + pad)) * 255 / 127)
    scale = 255 / side
    want = [
        127 + (cx + (w - 1) / 2 - px - (pw - 1) / 2) * scale,
        127 + (cy + (h - 1) / 2 - py - (ph - 1) / 2) * scale,
    ]
    np.testing.assert_allclose(boxes[1, 1], [*want, w * scale, h * scale], rtol=1e-9)


def test_rpn_loss_of_the_trained_tracker_is_low_only_for_the_true_boxes(tiny_model):
    """The shipped tracker localises the target: its RPN loss against the correctly converted
    boxes is well below the loss against boxes displaced by a few anchor strides."""
    seqs, sampler = _data()
    src = TrackerFeatureSource(tiny_model, seqs, rpn_weights=(1.0, 1.2), train_neck=False)
    batch = sampler.batch(np.random.default_rng(2), 6)
    with torch.no_grad():
        src.features(batch, torch.device("cpu"))
        true_loss, stats = src.tracker_loss(batch)
        right = src.search_boxes
        src.search_boxes = lambda b: right(b) + np.array([40.0, -32.0, 0.0, 0.0])
        src.features(batch, torch.device("cpu"))
        shifted, _ = src.tracker_loss(batch)
    assert stats["rpn"] == pytest.approx(stats["rpn_cls"] + 1.2 * stats["rpn_loc"], rel=1e-6)
    assert float(true_loss) < 0.6 * float(shifted), (float(true_loss), float(shifted))


@pytest.mark.parametrize("kind", ["visual", "joint"])
def test_joint_loss_decreases_backbone_frozen_neck_and_head_train(tiny_model, kind):
    import copy

    torch.manual_seed(0)
    model = copy.deepcopy(tiny_model)
    seqs, sampler = _data()
    src = TrackerFeatureSource(model, seqs, neck_lr=1e-3, head_lr=1e-3, rpn_weights=(1.0, 1.2))
    if kind == "visual":
        net = VisualPredictorNet(dwconv_hd=8, hidden_2=16, hidden_3=16)
        actor = VisualActor(net, src)
    else:
        net = JointPredictorNet(dwconv_hd=8, hidden_1=16, hidden_2=16, hidden_3=16)
        actor = JointActor(net, src)
    groups = [{"params": list(net.parameters()), "lr": 3e-3}, *src.param_groups()]
    assert [g["lr"] for g in groups[1:]] == [1e-3, 1e-3]
    assert len(groups[2]["params"]) == len(list(model.rpn_head.parameters()))
    backbone, neck, head = _state(model.backbone), _state(model.neck), _state(model.rpn_head)
    batch = sampler.batch(np.random.default_rng(7), 4)

    def combined():
        net.eval()
        with torch.no_grad():
            loss, stats = actor(batch)
        return float(loss), stats

    before, stats0 = combined()
    assert {"rpn", "rpn_cls", "rpn_loc"} <= stats0.keys()
    trainer = quiet_trainer(actor, groups, sampler, batch_size=8)
    for _ in range(10):  # the same batch: the combined loss must fall
        for m in actor.modules():  # the predictor, the neck and the head train (official model.train())
            m.train()
        loss, _ = actor(batch)
        trainer.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        trainer.optimizer.step()
    for m in actor.modules():
        m.eval()
    after, stats1 = combined()
    assert after < 0.8 * before, (before, after)
    assert stats1["rpn"] < stats0["rpn"], (stats0["rpn"], stats1["rpn"])
    for k, v in model.backbone.state_dict().items():
        assert torch.equal(v, backbone[k]), f"backbone tensor {k} changed"
    assert any(not torch.equal(v, neck[k]) for k, v in model.neck.state_dict().items())
    assert any(not torch.equal(v, head[k]) for k, v in model.rpn_head.state_dict().items())
    # the head's BatchNorm trains too (running statistics follow the batches); the backbone's is frozen
    assert any(not torch.equal(v, head[k]) for k, v in model.rpn_head.state_dict().items() if "running" in k)


def test_rpn_loss_without_features_call_is_an_error(tiny_model):
    seqs, sampler = _data(n_seq=1)
    src = TrackerFeatureSource(tiny_model, seqs, rpn_weights=(1.0, 1.2))
    with pytest.raises(RuntimeError, match="must follow features"):
        src.tracker_loss(sampler.batch(np.random.default_rng(0), 1))


def test_train_command_with_tracker_features_stores_neck_and_head(tmp_path):
    import pvtpp
    from pvtpp.config import from_dict
    from pvtpp.predictors.loading import _torch_load
    from pvtpp.train.config import TrainConfig
    from pvtpp.train.run import train

    raw = {
        "net": {"kind": "visual", "dwconv_hd": 8, "hidden_2": 16, "hidden_3": 16},
        "data": {"synthetic": {"n_sequences": 2, "n_frames": 40}},
        "sampling": {"samples_per_epoch": 4},
        "optim": {"epochs": 1, "batch_size": 4, "neck_lr": 1e-3, "head_lr": 1e-3},
        "features": "tracker",
        "tracker": "siamrpn-tiny-v1",
    }
    out = train(from_dict(TrainConfig, raw), tmp_path / "pv.pt", progress=False)
    ckpt = _torch_load(out)
    prefixes = {k.split(".")[0] for k in ckpt["tracker_state_dict"]}
    assert prefixes == {"neck", "rpn_head"}
    (epoch,) = ckpt["history"]
    assert epoch["rpn"] > 0 and epoch["rpn"] == pytest.approx(
        epoch["rpn_cls"] + 1.2 * epoch["rpn_loc"], rel=1e-5
    )
    assert pvtpp.load_predictor(str(out)).network.conv_search[0].out_channels == 8
    # frozen tracker (neck_lr 0, no RPN loss): nothing of the tracker is stored or trained
    raw["optim"] |= {"neck_lr": 0.0}
    raw["loss"] = {"rpn_cls": 0.0, "rpn_loc": 0.0}
    ckpt = _torch_load(train(from_dict(TrainConfig, raw), tmp_path / "pv0.pt", progress=False))
    assert "rpn" not in ckpt["history"][0]
    assert "tracker_state_dict" not in ckpt and ckpt["tracker"] == "siamrpn-tiny-v1"


def test_tracker_feature_sequences_follow_the_trajectories_with_rendered_smooth_ones():
    from pvtpp.config import from_dict
    from pvtpp.train.config import TrainConfig
    from pvtpp.train.run import _image_sequences, load_trajectories

    cfg = from_dict(
        TrainConfig,
        {"data": {"synthetic": {"n_sequences": 2, "n_frames": 30}, "smooth_extra": 2}, "features": "tracker"},
    )
    seqs, trajs = _image_sequences(cfg), load_trajectories(cfg)
    assert len(seqs) == len(trajs) == 4
    for seq, traj in zip(seqs, trajs):
        np.testing.assert_array_equal(seq.gt_xywh, traj)
    x, y, w, h = trajs[3][10]
    img = seqs[3].frame(10)
    # the target's checker colours are drawn inside its box
    patch = img[int(y) + 2 : int(y + h) - 2, int(x) + 2 : int(x + w) - 2].reshape(-1, 3)
    assert {(20, 200, 240), (200, 40, 40)} <= {tuple(int(c) for c in px) for px in patch}
