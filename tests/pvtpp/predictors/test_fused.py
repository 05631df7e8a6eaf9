"""The fused NumPy evaluation of P_M equals the module to float32 rounding, and follows its changes."""

import numpy as np
import pytest
import torch

from pvtpp.models.fused import FusedMotionNet
from pvtpp.models.predictors import MotionPredictorNet
from pvtpp.predictors.learned import MotionPredictor
from pvtpp.predictors.loading import read_predictor_checkpoint
from pvtpp.types import Box, TrackResult


def _randomise(net, seed):
    """Random values in every tensor, BatchNorm statistics and LayerNorm affines included."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, t in [*net.named_parameters(), *net.named_buffers()]:
            if t.dtype == torch.int64:
                continue
            if "running_var" in name:
                t.copy_(torch.rand(t.shape, generator=g) * 2 + 0.1)
            else:
                t.copy_(torch.randn(t.shape, generator=g) * 0.7)
    return net.eval()


def _inputs(k, n=64, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.normal(0.0, 0.3, (n, k, 8))).astype(np.float32)


def _check_equal(fused, net, x):
    with torch.no_grad():
        ref32 = net(torch.from_numpy(x)).numpy()
        ref64 = net.double()(torch.from_numpy(x).double()).numpy()
        net.float()
    got = fused(x)
    assert got.dtype == np.float32 and got.shape == ref32.shape
    scale = np.abs(ref64).max()
    # both float32 evaluations are within float32 rounding of the exact (float64) value
    np.testing.assert_allclose(got, ref64, rtol=0, atol=2e-6 * scale)
    np.testing.assert_allclose(got, ref32, rtol=0, atol=2e-6 * scale)
    return got


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"num_output": 12},
        {"hidden_1": 16, "hidden_2": 24, "hidden_3": 8, "num_output": 5, "num_input": 4},
    ],
)
def test_fused_equals_the_module_on_random_weights(kwargs):
    net = _randomise(MotionPredictorNet(**kwargs), seed=3)
    fused = FusedMotionNet.from_module(net)
    x = _inputs(net.num_input)
    batch = _check_equal(fused, net, x)
    # one sample (k×8) gives that sample's row of the batched result
    np.testing.assert_array_equal(fused(x[5]), fused(x[5:6])[0])
    np.testing.assert_allclose(fused(x[5]), batch[5], rtol=0, atol=1e-6 * np.abs(batch).max())


def test_fused_equals_an_official_layout_checkpoint(tmp_path):
    g = torch.Generator().manual_seed(11)
    sd = {}
    for k, v in MotionPredictorNet().state_dict().items():
        if v.dtype == torch.int64:
            sd[f"module.predictor.{k}"] = torch.randint(0, 1000, v.shape, generator=g)
        elif "running_var" in k:
            sd[f"module.predictor.{k}"] = torch.rand(v.shape, generator=g) + 0.1
        else:
            sd[f"module.predictor.{k}"] = torch.randn(v.shape, generator=g)
    path = tmp_path / "official.pth"
    torch.save({"epoch": 1, "state_dict": sd, "optimizer": {}}, path)
    net = read_predictor_checkpoint(path).network
    _check_equal(FusedMotionNet.from_module(net), net, _inputs(3, seed=1))


def _forecast(pred, seed=0):
    pred.reset(Box(300, 200, 60, 40), 0, (1280, 720))
    rng = np.random.default_rng(seed)
    x, y = 300.0, 200.0
    for f in range(1, 6):
        x, y = x + rng.normal(4, 2), y + rng.normal(-2, 2)
        pred.update(TrackResult(f, Box(x, y, 60 + rng.normal(0, 1), 40), 1.0, f / 30, f / 30))
    return pred.forecast_motions()


def test_predictor_fast_path_follows_the_network():
    """The predictor's forecasts through the fused path equal the module path, and the fused
    evaluation is re-derived whenever the network changes (load_state_dict, optimiser step,
    another network)."""
    net = _randomise(MotionPredictorNet(num_output=4), seed=5)
    fast = MotionPredictor(network=net)
    slow = MotionPredictor(network=net, fast_path=False)
    assert slow.fused_network() is None
    a = _forecast(fast)
    first = fast.fused_network()
    assert first is not None and fast.fused_network() is first  # built once, reused
    np.testing.assert_allclose(a, _forecast(slow), rtol=0, atol=1e-5 * np.abs(a).max())
    # new weights loaded in place
    net.load_state_dict(_randomise(MotionPredictorNet(num_output=4), seed=6).state_dict())
    b = _forecast(fast)
    assert fast.fused_network() is not first
    assert np.abs(b - a).max() > 1e-3
    np.testing.assert_allclose(b, _forecast(slow), rtol=0, atol=1e-5 * np.abs(b).max())
    # an optimiser step (in-place update of a parameter)
    second = fast.fused_network()
    with torch.no_grad():
        net.out_decode[2].bias.add_(0.5)
    c = _forecast(fast)
    assert fast.fused_network() is not second
    np.testing.assert_allclose(c, _forecast(slow), rtol=0, atol=1e-5 * np.abs(c).max())
    # another network object
    fast.network = _randomise(MotionPredictorNet(num_output=4), seed=7)
    slow.network = fast.network
    d = _forecast(fast)
    np.testing.assert_allclose(d, _forecast(slow), rtol=0, atol=1e-5 * np.abs(d).max())
    # a network in training mode goes through the module
    fast.network.train()
    assert fast.fused_network() is None


def test_fused_rejects_a_wrong_input_shape():
    fused = FusedMotionNet.from_module(MotionPredictorNet().eval())
    with pytest.raises(ValueError, match="expected"):
        fused(np.zeros((3, 7), np.float32))
    with pytest.raises(ValueError, match="expected"):
        fused(np.zeros((2, 4, 8), np.float32))
