"""``features: tracker-encoded``: P_V / P_MV trained on cached outputs of their own frozen
first layers (``conv_kernel``, ``conv_search``) give the losses of the same network on the crops,
and only the layers after them learn."""

import numpy as np
import pytest
import torch

from pvtpp.models.predictors import JointPredictorNet, VisualPredictorNet
from pvtpp.train.actors import JointActor, VisualActor
from pvtpp.train.feature_cache import CachedFeatureSource, CacheSpec, EncodedFeatureSource
from pvtpp.train.features import TrackerFeatureSource
from tests.pvtpp.train.test_feature_cache import DATA, STRIDES, _setup  # the same tiny model and data
from tests.pvtpp.train.trainers import quiet_trainer


def _net(kind):
    torch.manual_seed(1)
    if kind == "visual":
        return VisualPredictorNet(num_output=2, dwconv_hd=8, hidden_2=16)
    return JointPredictorNet(num_output=2, dwconv_hd=8, hidden_1=16, hidden_2=16)


def _losses(actor, sampler, n=3):
    with torch.no_grad():
        return [actor(sampler.batch(np.random.default_rng([0, e]), 3))[0].item() for e in range(n)]


@pytest.mark.parametrize(("kind", "actor_class"), [("visual", VisualActor), ("joint", JointActor)])
def test_encoded_cache_gives_the_losses_of_the_crops(tmp_path, kind, actor_class):
    model, seqs, sampler = _setup()
    net = _net(kind).eval()  # the encoders in eval mode on both paths (frozen: their run-time statistics)
    live = actor_class(net, TrackerFeatureSource(model, seqs, train_neck=False))
    src = EncodedFeatureSource(
        model, seqs, net, cache_root=tmp_path, data=DATA, strides=STRIDES, dtype="float32", train_neck=False
    )
    assert src.encoded and src.cache.done() == 2
    template, search = src.features(sampler.batch(np.random.default_rng(0), 3), torch.device("cpu"))
    assert template.shape == (3, 8, 5, 5) and search.shape == (3, 3, 8, 29, 29)
    cached = actor_class(net, src)
    np.testing.assert_allclose(_losses(cached, sampler), _losses(live, sampler), rtol=2e-5)


def test_encoded_training_keeps_the_encoders_and_trains_the_rest(tmp_path):
    model, seqs, sampler = _setup()
    net = _net("visual")
    before = {k: v.clone() for k, v in net.state_dict().items()}
    src = EncodedFeatureSource(
        model, seqs, net, cache_root=tmp_path, data=DATA, strides=STRIDES, dtype="float16", train_neck=False
    )
    actor = VisualActor(net, src)
    trainer = quiet_trainer(
        actor, [{"params": list(net.parameters()), "lr": 1e-2}], sampler, batch_size=3, epochs=3
    )
    history = trainer.fit().history
    assert all(np.isfinite(h["loss"]) for h in history)
    after = net.state_dict()
    frozen = [k for k in before if k.startswith(("conv_kernel.", "conv_search."))]
    assert frozen and all(torch.equal(before[k], after[k]) for k in frozen)
    moved = [
        k for k in before if k.startswith(("interact.", "hidden_conv.", "out_decode_v.")) and "weight" in k
    ]
    assert moved and all(not torch.equal(before[k], after[k]) for k in moved)


def test_encoded_cache_is_keyed_by_the_encoders_and_refuses_a_trainable_neck(tmp_path):
    model, seqs, _ = _setup()
    kw = {"cache_root": tmp_path, "data": DATA, "strides": STRIDES, "dtype": "float32", "train_neck": False}
    a = EncodedFeatureSource(model, seqs, _net("visual"), **kw).cache
    net = _net("visual")
    with torch.no_grad():
        net.conv_search[0].weight.mul_(1.01)
    b = EncodedFeatureSource(model, seqs, net, **kw).cache
    backbone = CachedFeatureSource(model, seqs, tmp_path, DATA, STRIDES, "float32", train_neck=False).cache
    assert len({a.dir, b.dir, backbone.dir}) == 3
    with pytest.raises(ValueError, match="tracker frozen"):
        EncodedFeatureSource(model, seqs, _net("visual"), **{**kw, "train_neck": True})


def test_backbone_stage_keeps_its_cache_key():
    """The key of a backbone-stage cache is the one it had before ``encoder_sha256`` existed (a cache
    built then is still found)."""
    spec = CacheSpec("ab" * 32, {"source": "synthetic", "seed": 3}, (2, 3, 4), 127, 255, 0.5, "float16")
    assert spec.key == "973039f8ecd36dd7"
    assert CacheSpec(**{**spec.__dict__, "encoder_sha256": "cd" * 32}).key != spec.key


@pytest.mark.parametrize("kind", ["visual", "joint"])
def test_forward_from_encoded_features_is_the_forward(kind):
    net = _net(kind).eval()
    gen = torch.Generator().manual_seed(2)
    template, search = torch.randn(2, 256, 7, 7, generator=gen), torch.randn(2, 3, 256, 31, 31, generator=gen)
    with torch.no_grad():
        if kind == "visual":
            torch.testing.assert_close(
                net.forward_encoded(*net.encode(template, search)), net(template, search)
            )
        else:
            motion = torch.randn(2, 3, 8, generator=gen)
            for a, b in zip(
                net.forward_all_encoded(motion, *net.encode(template, search)),
                net.forward_all(motion, template, search),
            ):
                torch.testing.assert_close(a, b)
        kern, srch = net.encode(template, search)
        torch.testing.assert_close(
            net.auxiliary_encoded(kern, srch[:, 1]), net.auxiliary(template, search[:, 1])
        )
