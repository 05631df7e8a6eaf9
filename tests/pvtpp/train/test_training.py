"""Training: loss decreases, exact resume, atomic checkpoints with their config, the CLI."""

import numpy as np
import pytest
import torch

import pvtpp
from pvtpp.cli import main as pvtpp_main
from pvtpp.config import from_dict
from pvtpp.models.predictors import JointPredictorNet, MotionPredictorNet
from pvtpp.predictors.kalman import KalmanParams, KalmanPredictor
from pvtpp.train.actors import JointActor, KalmanActor, KalmanModule, MotionActor, RandomFeatureSource
from pvtpp.train.config import TrainConfig
from pvtpp.train.run import train
from pvtpp.train.sampling import SamplingConfig, TemporalSampler
from pvtpp.train.trainer import lr_factor
from pvtpp.train.trajectories import TrajectoryConfig, make_trajectories
from pvtpp.types import Box, TrackResult
from tests.pvtpp.train.trainers import quiet_trainer

TINY = {
    "data": {"synthetic": {"n_sequences": 20, "n_frames": 60}},
    "sampling": {"samples_per_epoch": 256},
    "optim": {"epochs": 2, "batch_size": 32},
}


def _sampler(n_targets=3):
    trajs = make_trajectories(TrajectoryConfig(num_sequences=30, length_frames=80), seed=11)
    return TemporalSampler(trajs, SamplingConfig(num_targets=n_targets))


def _trainer(actor, params, sampler, epochs, lr=0.01, **kw):
    return quiet_trainer(
        actor,
        [{"params": params, "lr": lr}],
        sampler,
        epochs=epochs,
        batch_size=64,
        samples_per_epoch=640,
        weight_decay=1e-4,
        seed=5,
        **kw,
    )


def _held_out_loss(actor, sampler, seed=99, size=512):
    for m in actor.modules():
        m.eval()
    with torch.no_grad():
        return float(actor(sampler.batch(np.random.default_rng(seed), size))[0])


def test_motion_training_loss_decreases():
    torch.manual_seed(0)
    sampler = _sampler()
    net = MotionPredictorNet()
    actor = MotionActor(net)
    before = _held_out_loss(actor, sampler)
    state = _trainer(actor, list(net.parameters()), sampler, epochs=4).fit()
    after = _held_out_loss(actor, sampler)
    assert after < 0.7 * before, (before, after)
    assert state.history[-1]["loss"] < state.history[0]["loss"]


def test_joint_training_with_random_features_decreases():
    torch.manual_seed(0)
    sampler = _sampler()
    net = JointPredictorNet(dwconv_id=8, dwconv_hd=8, hidden_1=32)
    actor = JointActor(net, RandomFeatureSource(channels=8, seed=1))
    before = _held_out_loss(actor, sampler, size=128)
    _trainer(actor, list(net.parameters()), sampler, epochs=2).fit()
    after = _held_out_loss(actor, sampler, size=128)
    assert after < 0.8 * before, (before, after)


def test_learnable_kf_starts_as_the_official_filter_and_improves():
    sampler = _sampler(n_targets=4)
    module = KalmanModule()
    batch = sampler.batch(np.random.default_rng(1), 4)
    with torch.no_grad():
        fc = module(torch.from_numpy(batch.input_boxes).double(), torch.from_numpy(batch.stride), 4).numpy()
    # the official filter with every measurement accepted gives the same forecasts
    for b in range(4):
        kf = KalmanPredictor(params=KalmanParams(iou_gate=0.0))
        boxes = batch.input_boxes[b].astype(float)
        kf.reset(Box(*boxes[0]), 0)
        L = int(batch.stride[b])
        for i, box in enumerate(boxes[1:], 1):
            kf.update(TrackResult(i * L, Box(*box), 1.0, 0.0, 0.0))
        pred = kf.predict([3 * L + n for n in range(1, 5)])
        np.testing.assert_allclose(np.array([p.box.to_xywh() for p in pred]), fc[b], rtol=1e-9, atol=1e-6)
    actor = KalmanActor(module)
    before = _held_out_loss(actor, sampler)
    _trainer(actor, list(module.parameters()), sampler, epochs=3, lr=0.05).fit()
    assert _held_out_loss(actor, sampler) < before


def test_lr_schedule():
    assert lr_factor(0, [15, 30], 0.1) == 1.0
    assert lr_factor(15, [15, 30], 0.1) == pytest.approx(0.1)
    assert lr_factor(45, [15, 30], 0.1) == pytest.approx(0.01)


def test_resume_equals_uninterrupted_run(tmp_path):
    cfg2 = from_dict(TrainConfig, TINY)
    full = train(cfg2, tmp_path / "full.pt", progress=False)
    cfg1 = from_dict(TrainConfig, {**TINY, "optim": {**TINY["optim"], "epochs": 1}})
    part = tmp_path / "part.pt"
    train(cfg1, part, progress=False)
    assert torch.load(part, weights_only=True)["epoch"] == 1
    train(cfg2, part, resume=True, progress=False)
    a, b = torch.load(full, weights_only=True), torch.load(part, weights_only=True)
    assert b["epoch"] == 2 and a["history"] == b["history"]
    for k in a["state_dict"]:
        assert torch.equal(a["state_dict"][k], b["state_dict"][k]), k
    assert a["config"]["optim"]["batch_size"] == 32
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporaries
    other = from_dict(TrainConfig, {**TINY, "seed": 1})
    with pytest.raises(ValueError, match="different config"):
        train(other, part, resume=True, progress=False)


def test_cli_trains_a_loadable_checkpoint(tmp_path, capsys):
    out = tmp_path / "m.pt"
    args = ["train", "--out", str(out), "--no-progress", "--set", "data.synthetic.n_sequences=20"]
    args += ["--set", "data.synthetic.n_frames=60", "--set", "sampling.samples_per_epoch=128"]
    args += ["--set", "optim.epochs=1", "--set", "optim.batch_size=32", "--set", "net.num_output=5"]
    assert pvtpp_main(args) == 0
    pred = pvtpp.load_predictor(out)
    assert pred.name == "pvtpp-m" and pred.num_heads == 5
    assert pvtpp_main(["train", "--out", str(out), "--set", "optim.epoch=1"]) == 2
    assert "pvtpp: error:" in (err := capsys.readouterr().err) and "optim.epoch" in err


def test_official_targets_schedule_option_reaches_the_checkpoint(tmp_path):
    # net.schedule_targets: official -> the trained predictor forecasts the official offsets
    # gap … min(2·gap + 2, N) only (here N = 3, frame 4 processed next after 2: offsets 2, 3)
    tiny = {**TINY, "optim": {"epochs": 1, "batch_size": 32}}
    cfg = from_dict(TrainConfig, {**tiny, "net": {"schedule_targets": "official"}})
    out = tmp_path / "m.pt"
    train(cfg, out, progress=False)
    pred = pvtpp.load_predictor(out)
    assert pred.schedule.targets == "official"
    pred.reset(Box(100, 100, 20, 20), 0)
    for f in (1, 2):
        pred.update(TrackResult(f, Box(100 + f, 100, 20, 20), 1.0, f / 30, f / 30))
    pred.update(TrackResult(3, Box(103, 100, 20, 20), 1.0, 3 / 30, 5 / 30))  # done when 5 is shown
    assert pred.gap_frames() == 2
    srcs = [p.source.value for p in pred.predict([4, 5, 6, 7])]
    assert srcs == ["tracker", "predictor", "predictor", "tracker"]
    with pytest.raises(ValueError, match="schedule_targets"):
        from_dict(TrainConfig, {"net": {"schedule_targets": "every"}})


def test_motion_convention_option_reaches_the_checkpoint(tmp_path):
    # net.motion_convention: the run-time rule of the trained predictor (default official)
    tiny = {**TINY, "optim": {"epochs": 1, "batch_size": 32}}
    for convention in ("project", "official"):
        net = {"motion_convention": convention} if convention == "project" else {}
        out = tmp_path / f"{convention}.pt"
        train(from_dict(TrainConfig, {**tiny, "net": net}), out, progress=False)
        assert pvtpp.load_predictor(out).motion_convention == convention
    with pytest.raises(ValueError, match="motion_convention"):
        from_dict(TrainConfig, {"net": {"motion_convention": "pysot"}})


def test_training_data_sources():
    from pvtpp.train.run import load_trajectories

    cfg = from_dict(
        TrainConfig, {"data": {"synthetic": {"n_sequences": 3, "n_frames": 50}, "smooth_extra": 2}}
    )
    trajs = load_trajectories(cfg)
    assert len(trajs) == 5 and trajs[0].shape == (50, 4) and trajs[3].shape == (300, 4)
    again = load_trajectories(cfg)
    np.testing.assert_array_equal(trajs[1], again[1])
    with pytest.raises(ValueError, match="data.path is required"):
        load_trajectories(from_dict(TrainConfig, {"data": {"source": "got10k"}}))
