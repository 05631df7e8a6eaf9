"""The backbone feature cache (``data.feature_cache``): training on it equals training on crops."""

import json

import numpy as np
import pytest
import torch

from pvtpp.data.synthetic import make_synthetic
from pvtpp.models.predictors import VisualPredictorNet
from pvtpp.models.siamrpn import PRESETS, SiamRPN
from pvtpp.train.actors import VisualActor
from pvtpp.train.feature_cache import CachedFeatureSource, FeatureCache
from pvtpp.train.features import TrackerFeatureSource
from pvtpp.train.sampling import SamplingConfig, TemporalSampler
from tests.pvtpp.train.trainers import quiet_trainer

DATA = {"source": "synthetic", "n_sequences": 2, "n_frames": 16, "seed": 3}
STRIDES = (2, 3, 4)


def _setup(noise_crops=False):
    torch.manual_seed(0)
    model = SiamRPN(PRESETS["siamrpn_tiny"]).eval()
    seqs = list(make_synthetic(n_sequences=2, n_frames=16, seed=3))
    cfg = SamplingConfig(
        num_targets=2, latency_frames=2, jitter_frames=1, input_noise=0.05, noise_crops=noise_crops
    )
    return model, seqs, TemporalSampler([s.gt_xywh for s in seqs], cfg)


def _train(source, sampler, epochs=2):
    torch.manual_seed(1)
    net = VisualPredictorNet(num_output=2, dwconv_hd=8, hidden_2=16)
    actor = VisualActor(net, source)
    trainer = quiet_trainer(
        actor, [{"params": list(net.parameters()), "lr": 1e-3}], sampler, batch_size=3, epochs=epochs
    )
    return [h["loss"] for h in trainer.fit().history]


def _losses(source, sampler, n=4):
    """The losses of one fixed network on the first ``n`` batches of epochs 0…n-1."""
    torch.manual_seed(1)
    actor = VisualActor(VisualPredictorNet(num_output=2, dwconv_hd=8, hidden_2=16), source)
    with torch.no_grad():
        return [actor(sampler.batch(np.random.default_rng([0, e]), 3))[0].item() for e in range(n)]


def test_cached_training_gives_the_uncached_losses(tmp_path):
    """The same batches give the same losses from the cache as from the crops (float32 storage:
    to float rounding; float16: to its precision), and so does a short training run (AdamW's first
    steps amplify the backbone's batch-size rounding, 1e-9, to ~1e-3 in the second epoch)."""
    model, seqs, sampler = _setup()
    live_src = TrackerFeatureSource(model, seqs, train_neck=False)
    cached_src = CachedFeatureSource(model, seqs, tmp_path, DATA, STRIDES, "float32", train_neck=False)
    np.testing.assert_allclose(_losses(cached_src, sampler), _losses(live_src, sampler), rtol=2e-5)
    np.testing.assert_allclose(_train(cached_src, sampler), _train(live_src, sampler), rtol=1e-2)
    assert cached_src.cache.done() == 2
    half = CachedFeatureSource(model, seqs, tmp_path, DATA, STRIDES, "float16", train_neck=False)
    np.testing.assert_allclose(_losses(half, sampler), _losses(live_src, sampler), rtol=2e-3)
    assert len([p for p in tmp_path.iterdir() if p.is_dir()]) == 2  # one folder per dtype


def test_cache_folder_is_keyed_by_backbone_and_data_and_resumes(tmp_path):
    model, seqs, _ = _setup()
    a = CachedFeatureSource(model, seqs, tmp_path, DATA, STRIDES, "float32", train_neck=False).cache
    manifest = json.loads(a.manifest_path.read_text())
    assert manifest["sequences_done"] == 2 and manifest["spec"]["strides"] == list(STRIDES)
    other_data = FeatureCache(tmp_path, type(a.spec)(**{**a.spec.__dict__, "data": {**DATA, "seed": 4}}))
    assert other_data.dir != a.dir and other_data.done() == 0
    with torch.no_grad():
        next(model.backbone.parameters()).mul_(1.01)
    b = CachedFeatureSource(model, seqs, tmp_path, DATA, STRIDES, "float32", train_neck=False).cache
    assert b.dir != a.dir
    # an interrupted build (manifest says one sequence) resumes with the second only
    (b.dir / "seq0001.x.L0.npy").unlink()
    b._write_manifest(1, 1)
    b.build(TrackerFeatureSource(model, seqs, train_neck=False))
    assert b.done() == 2 and (b.dir / "seq0001.x.L0.npy").exists()


def test_cached_source_refuses_crops_centred_on_noised_boxes(tmp_path):
    model, seqs, sampler = _setup(noise_crops=True)
    src = CachedFeatureSource(model, seqs, tmp_path, DATA, STRIDES, "float32", train_neck=False)
    rng = np.random.default_rng(0)
    batch = next(
        b
        for b in (sampler.batch(rng, 2) for _ in range(20))
        if any(
            not np.array_equal(s.crop_boxes, seqs[s.sequence].gt_xywh[list(s.input_frames)])
            for s in b.samples
        )
    )
    with pytest.raises(ValueError, match="noise_crops=false"):
        src.features(batch, torch.device("cpu"))


def test_noise_crops_false_keeps_noise_on_motions_and_crops_on_ground_truth():
    _, seqs, sampler = _setup(noise_crops=False)
    rng = np.random.default_rng(0)
    samples = [sampler.sample(rng) for _ in range(20)]
    noised = [
        s for s in samples if not np.allclose(s.input_boxes, seqs[s.sequence].gt_xywh[list(s.input_frames)])
    ]
    assert noised
    for s in samples:
        np.testing.assert_array_equal(s.crop_boxes, seqs[s.sequence].gt_xywh[list(s.input_frames)])
