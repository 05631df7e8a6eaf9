"""Predictor networks: official key layout, and outputs equal to an independent functional reference."""

import json
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from pvtpp.models.predictors import (
    JointPredictorNet,
    MotionPredictorNet,
    VisualPredictorNet,
    count_macs,
)

#: the official predictors' state-dict layout (see tests/fixtures/README.md)
KEYS = Path(__file__).resolve().parents[2] / "fixtures" / "reference" / "pvtpp_predictor_keys.json"
NETS = {"motion": MotionPredictorNet, "visual": VisualPredictorNet, "joint": JointPredictorNet}


def _reference_layout():
    return json.loads(KEYS.read_text())["predictors"]


@pytest.mark.parametrize("kind", sorted(NETS))
def test_state_dict_matches_official_layout(kind):
    ref = _reference_layout()[kind]
    sd = NETS[kind]().state_dict()
    assert [(k, list(v.shape)) for k, v in sd.items()] == [(e["key"], e["shape"]) for e in ref["state_dict"]]
    assert (
        sum(v.numel() for k, v in sd.items() if "running" not in k and "num_batches" not in k)
        == ref["num_params"]
    )


def _randomise(net, seed=0):
    """Random weights and BN statistics so that eval-mode BN is not the identity."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, t in net.state_dict().items():
            if t.dtype == torch.int64:
                continue
            if "running_var" in name:
                t.copy_(torch.rand(t.shape, generator=g) + 0.5)
            else:
                t.copy_(torch.randn(t.shape, generator=g) * 0.3)
    return net.eval()


# ----- an independent functional formulation of the documented layer order ----------------------------
def _bn(x, s, p):
    return F.batch_norm(
        x, s[p + ".running_mean"], s[p + ".running_var"], s[p + ".weight"], s[p + ".bias"], False
    )


def _ln_relu_lin(x, s, p):
    x = F.layer_norm(x, (x.shape[-1],), s[p + ".0.weight"], s[p + ".0.bias"])
    return F.linear(F.relu(x), s[p + ".2.weight"], s[p + ".2.bias"])


def _motion_cue(m, s, temporal):
    x = F.layer_norm(
        F.linear(m, s["input_encode.0.weight"], s["input_encode.0.bias"]),
        (s["input_encode.0.bias"].numel(),),
        s["input_encode.1.weight"],
        s["input_encode.1.bias"],
    )
    x = F.relu(x).permute(0, 2, 1)
    x = F.conv1d(x, s[temporal + ".0.weight"], s[temporal + ".0.bias"], padding=1)
    return F.relu(_bn(x, s, temporal + ".1")).mean(dim=2)


def _mid(x, s, p):
    return F.relu(_bn(F.linear(x, s[p + ".0.weight"], s[p + ".0.bias"]), s, p + ".1"))


def _heads(x, s, heads, dec, n):
    outs = [F.linear(x, s[f"{heads}.{i}.weight"], s[f"{heads}.{i}.bias"]) for i in range(n)]
    return _ln_relu_lin(torch.stack(outs, 1), s, dec)


def _xcorr_ref(x, z):
    """Per-sample, per-channel correlation, one 2-D conv at a time."""
    return torch.stack(
        [
            torch.stack([F.conv2d(x[i, c][None, None], z[i, c][None, None])[0, 0] for c in range(x.shape[1])])
            for i in range(x.shape[0])
        ]
    )


def _visual_cue(z, xs, s, interact):
    _b, k = xs.shape[:2]
    zk = F.relu(_bn(F.conv2d(z, s["conv_kernel.0.weight"]), s, "conv_kernel.1"))
    outs = []
    for t in range(k):
        xk = F.relu(_bn(F.conv2d(xs[:, t], s["conv_search.0.weight"]), s, "conv_search.1"))
        corr = _xcorr_ref(xk, zk)
        corr = F.relu(_bn(F.conv2d(corr, s["hidden_conv.0.weight"]), s, "hidden_conv.1"))
        outs.append(corr)
    vol = torch.stack(outs, dim=2)  # B×C×T×H×W
    vol = F.conv3d(vol, s[interact + ".0.weight"], s[interact + ".0.bias"], padding=1)
    return F.relu(_bn(vol, s, interact + ".1")).mean(dim=(2, 3, 4))


def test_motion_forward_equals_reference():
    net = _randomise(MotionPredictorNet())
    s = net.state_dict()
    m = torch.randn(5, 3, 8)
    ref = _heads(_mid(_motion_cue(m, s, "temporal"), s, "mid_hidden"), s, "pred_head", "out_decode", 3)
    with torch.no_grad():
        out = net(m)
    assert out.shape == (5, 3, 4)
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-5)


def test_visual_and_joint_forward_equal_reference():
    kw = {"dwconv_id": 8, "dwconv_hd": 6}
    vis = _randomise(VisualPredictorNet(**kw), 1)
    s = vis.state_dict()
    z, xs, m = torch.randn(2, 8, 7, 7), torch.randn(2, 3, 8, 31, 31), torch.randn(2, 3, 8)
    with torch.no_grad():
        out_v = vis(z, xs)
        v_cue = _visual_cue(z, xs, s, "interact")
    torch.testing.assert_close(
        out_v,
        _heads(_mid(v_cue, s, "mid_hidden_v"), s, "pred_head_v", "out_decode_v", 3),
        rtol=1e-4,
        atol=1e-5,
    )

    joint = _randomise(JointPredictorNet(**kw), 2)
    s = joint.state_dict()
    with torch.no_grad():
        out_m, out_v, out_mv = joint.forward_all(m, z, xs)
        mv = joint(m, z, xs)
        vc = _visual_cue(z, xs, s, "interact_v")
        mc = _motion_cue(m, s, "interact_m")
    torch.testing.assert_close(mv, out_mv)
    torch.testing.assert_close(
        out_m, _heads(_mid(mc, s, "mid_hidden_m"), s, "pred_head_m", "out_decode_m", 3), rtol=1e-4, atol=1e-5
    )
    torch.testing.assert_close(
        out_v, _heads(_mid(vc, s, "mid_hidden_v"), s, "pred_head_v", "out_decode_v", 3), rtol=1e-4, atol=1e-5
    )
    ref_mv = _heads(_mid(torch.cat([vc, mc], 1), s, "mid_hidden_mv"), s, "pred_head_mv", "out_decode_mv", 3)
    torch.testing.assert_close(mv, ref_mv, rtol=1e-4, atol=1e-5)


def test_auxiliary_branch_shape_and_value():
    net = _randomise(VisualPredictorNet(dwconv_id=8, dwconv_hd=6), 3)
    s = net.state_dict()
    z, x = torch.randn(2, 8, 7, 7), torch.randn(2, 8, 31, 31)
    with torch.no_grad():
        aux = net.auxiliary(z, x)
        zk = F.relu(_bn(F.conv2d(z, s["conv_kernel.0.weight"]), s, "conv_kernel.1"))
        xk = F.relu(_bn(F.conv2d(x, s["conv_search.0.weight"]), s, "conv_search.1"))
        corr = _xcorr_ref(xk, zk)
        h = F.relu(_bn(F.conv2d(corr, s["pred_loc_head.0.weight"]), s, "pred_loc_head.1"))
        ref = F.conv2d(h, s["pred_loc_head.3.weight"], s["pred_loc_head.3.bias"]).mean(dim=(2, 3))
    assert aux.shape == (2, 4)
    torch.testing.assert_close(aux, ref, rtol=1e-4, atol=1e-5)


def test_sizes_are_configurable():
    net = MotionPredictorNet(hidden_1=16, hidden_2=8, hidden_3=12, num_output=7).eval()
    assert net(torch.randn(1, 3, 8)).shape == (1, 7, 4)
    assert net.state_dict()["out_decode.2.weight"].shape == (4, 12)
    j = JointPredictorNet(dwconv_id=16, dwconv_hd=8, hidden_1=16, num_output=5).eval()
    assert j(torch.randn(1, 3, 8), torch.randn(1, 16, 7, 7), torch.randn(1, 3, 16, 31, 31)).shape == (1, 5, 4)
    with pytest.raises(ValueError, match="motion: expected a 3-D tensor"):
        net(torch.randn(3, 8))


def test_motion_macs_by_hand():
    # Linear 8->64 per step (3), Conv1d 64->64 k3 over 3 steps, Linear 64->32, 3 heads 32->32, decoder 32->4 x3
    expected = 3 * 64 * 8 + 3 * 64 * 64 * 3 + 32 * 64 + 3 * 32 * 32 + 3 * 4 * 32
    assert count_macs(MotionPredictorNet().eval(), torch.randn(1, 3, 8)) == expected
