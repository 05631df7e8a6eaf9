"""SiamMask (pysot ``siammask_r50_l3``): the checkpoint's key layout (tests/fixtures/reference), strict
loads, output shapes, and the mask correlation and refine module on small hand-worked cases."""

import json
from pathlib import Path

import pytest
import torch

from pvtpp.models.rpn import xcorr_depthwise
from pvtpp.models.siammask import MaskCorr, Refine, SiamMask
from pvtpp.models.siamrpn import CheckpointError, load_state_dict_strict
from tests.pvtpp.trackers.test_siamrpn_checkpoint import _random_state_dict  # one layout -> tensors rule

REF = Path(__file__).resolve().parents[2] / "fixtures" / "reference" / "pysot_siammask_r50_l3_keys.json"


@pytest.fixture(scope="module")
def layout():
    return json.loads(REF.read_text())


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return SiamMask().eval()


def test_model_has_exactly_the_pysot_keys_and_shapes(model, layout):
    own = {k: list(v.shape) for k, v in model.state_dict().items()}
    ref = {e["key"]: e["shape"] for e in layout["state_dict"]}
    assert list(own) == list(ref)  # same keys in the same order
    assert own == ref
    assert len(own) == layout["num_tensors"]
    assert sum(p.numel() for p in model.parameters()) == layout["num_params"]
    for prefix, n in layout["prefix_counts"].items():
        assert sum(k.startswith(prefix + ".") for k in own) == n


def test_strict_load_of_the_pysot_layout(layout):
    sd = _random_state_dict(layout)
    m = SiamMask()
    load_state_dict_strict(m, {"state_dict": {"module." + k: v for k, v in sd.items()}}, where="siammask.pth")
    got = m.state_dict()
    assert all(torch.equal(got[k], sd[k]) for k in sd)
    # PVT++ release files add predictor.* keys: dropped
    load_state_dict_strict(m, {**sd, "predictor.fc.weight": torch.zeros(2)}, where="pvtpp.pth")


@pytest.mark.parametrize(
    "change, match",
    [
        ("missing", r"missing keys \(1\): refine_head\.post2\.bias"),
        ("extra", r"unexpected keys \(1\): rpn_head\.rpn2\.cls\.head\.3\.bias"),
        ("shape", r"key 'mask_head\.head\.3\.weight': shape \[63, 256, 1, 1\] in file"),
    ],
)
def test_strict_load_names_what_does_not_fit(layout, change, match):
    sd = _random_state_dict(layout)
    if change == "missing":
        del sd["refine_head.post2.bias"]
    elif change == "extra":
        sd["rpn_head.rpn2.cls.head.3.bias"] = torch.zeros(10)
    else:
        sd["mask_head.head.3.weight"] = torch.zeros(63, 256, 1, 1)
    with pytest.raises(CheckpointError, match=match):
        load_state_dict_strict(SiamMask(), sd, where="bad.pth")


def test_output_shapes_are_pysots(model, layout):
    shapes = layout["feature_shapes_eval"]
    g = torch.Generator().manual_seed(1)
    with torch.inference_mode():
        model.template(torch.rand(1, 3, 127, 127, generator=g) * 255)
        out = model.track(torch.rand(1, 3, 255, 255, generator=g) * 255)
        refined = model.mask_refine((0, 0))
        corner = model.mask_refine((24, 24))
    assert list(out["cls"].shape) == shapes["track.cls"]
    assert list(out["loc"].shape) == shapes["track.loc"]
    assert list(out["mask"].shape) == shapes["track.mask"]
    assert [list(f.shape) for f in model.zf] == shapes["zf"]
    assert [list(f.shape) for f in model.xf_refine] == shapes["xf"]
    assert list(model.xf[-1].shape) == [1, 256, 31, 31]  # what P_V reads, as for SiamRPN++
    assert list(refined.shape) == shapes["mask_refine(pos)"] == list(corner.shape)
    assert torch.isfinite(refined).all() and not torch.equal(refined, corner)


def test_mask_corr_returns_its_correlation_feature():
    torch.manual_seed(2)
    head = MaskCorr(8, 6, 9).eval()
    z, x = torch.randn(1, 8, 7, 7), torch.randn(1, 8, 31, 31)
    with torch.inference_mode():
        mask, feature = head(z, x)
        want = xcorr_depthwise(head.conv_search(x), head.conv_kernel(z))
        assert torch.equal(feature, want)
        assert torch.equal(mask, head.head(want))
        head.export_form = True  # the exportable correlation agrees to rounding
        assert torch.allclose(head(z, x)[1], want, atol=1e-5)
    assert list(mask.shape) == [1, 9, 25, 25] and list(feature.shape) == [1, 6, 25, 25]


def test_refine_windows_are_cut_around_the_cell():
    """Level 2 (31 x 31, pad 4, stride 1, 15 wide): cell (row 3, col 20) covers rows -1..13, cols 16..30."""
    lv = [
        torch.arange(125 * 125, dtype=torch.float32).reshape(1, 1, 125, 125) + 1,
        torch.arange(63 * 63, dtype=torch.float32).reshape(1, 1, 63, 63) + 1,
        torch.arange(31 * 31, dtype=torch.float32).reshape(1, 1, 31, 31) + 1,
    ]
    w0, w1, w2 = Refine.windows(lv, (3, 20))
    assert [tuple(w.shape[-2:]) for w in (w0, w1, w2)] == [(61, 61), (31, 31), (15, 15)]
    assert torch.equal(w2[0, 0, 0], torch.zeros(15))  # row -1: padding
    assert torch.equal(w2[0, 0, 1:, :], lv[2][0, 0, 0:14, 16:31])
    # level 0: pad 16, stride 4: rows 4*3-16 = -4 .. 56, cols 64 .. 124
    assert torch.equal(w0[0, 0, :4], torch.zeros(4, 61))
    assert torch.equal(w0[0, 0, 4:, :], lv[0][0, 0, 0:57, 64:125])
    # level 1: pad 8, stride 2: rows -2 .. 28, cols 32 .. 62
    assert torch.equal(w1[0, 0, 2:, :], lv[1][0, 0, 0:29, 32:63])
    # the last cell of a 25 x 25 map: level 2 rows 20 .. 34 (31..34 padding)
    w2 = Refine.windows(lv, (24, 24))[2]
    assert torch.equal(w2[0, 0, :11, :11], lv[2][0, 0, 20:31, 20:31])
    assert torch.equal(w2[0, 0, 11:], torch.zeros(4, 15))


def _identity_tap(conv, cin=0, cout=0):
    """Zero ``conv`` except a centre tap of 1 from channel ``cin`` to ``cout``."""
    with torch.no_grad():
        conv.weight.zero_()
        if conv.bias is not None:
            conv.bias.zero_()
        k = conv.weight.shape[-1] // 2
        conv.weight[cout, cin, k, k] = 1.0


def test_refine_last_stage_is_nearest_upsampling_of_the_level0_window():
    """A hand-worked chain: only channel 0 of level 0 passes (v0 and post2 are centre taps, all else 0),
    so the 127 x 127 mask is that 61 x 61 window upsampled nearest: out[i, j] = w[i*61//127, j*61//127]."""
    r = Refine().eval()
    with torch.no_grad():
        for p in r.parameters():
            p.zero_()
    _identity_tap(r.v0[0])
    _identity_tap(r.v0[2])
    _identity_tap(r.post2)
    lv0 = torch.arange(125 * 125, dtype=torch.float32).reshape(1, 1, 125, 125).repeat(1, 64, 1, 1)
    levels = [lv0, torch.randn(1, 256, 63, 63), torch.randn(1, 512, 31, 31)]
    corr = torch.randn(1, 256, 25, 25)
    pos = (10, 7)
    with torch.inference_mode():
        out = r(levels, corr, pos).reshape(127, 127)
    window = Refine.windows([lv0[:, :1]], pos)[0][0, 0]  # rows 24 .. 84, cols 12 .. 72 of level 0
    assert window[0, 0] == 24 * 125 + 12
    idx = torch.arange(127) * 61 // 127
    assert torch.equal(out, window[idx][:, idx])
    assert out[0, 0] == 24 * 125 + 12 and out[126, 126] == 84 * 125 + 72


def test_refine_first_stage_deconvolves_the_cells_correlation():
    """deconv (kernel 15, stride 15) of a 1 x 1 cell gives its 15 x 15 kernel; with h2 / post0 as
    centre taps and nothing else, post1 and post2 pass channel 0 on: the mask is the kernel slice
    upsampled 15 -> 31 -> 61 -> 127 (nearest), scaled by the cell's value."""
    r = Refine().eval()
    with torch.no_grad():
        for p in r.parameters():
            p.zero_()
        r.deconv.weight[0, 5] = torch.arange(225, dtype=torch.float32).reshape(15, 15)
    for conv in (r.h2[0], r.h2[2]):
        _identity_tap(conv)
    _identity_tap(r.post0, cin=0, cout=0)
    _identity_tap(r.h1[0])
    _identity_tap(r.h1[2])
    _identity_tap(r.post1)
    _identity_tap(r.h0[0])
    _identity_tap(r.h0[2])
    _identity_tap(r.post2)
    with torch.no_grad():  # route deconv channel 5 into h2's channel 0
        r.h2[0].weight.zero_()
        r.h2[0].weight[0, 5, 1, 1] = 1.0
    corr = torch.zeros(1, 256, 25, 25)
    corr[0, 0, 4, 9] = 2.0
    levels = [torch.randn(1, 64, 125, 125), torch.randn(1, 256, 63, 63), torch.randn(1, 512, 31, 31)]
    with torch.inference_mode():
        out = r(levels, corr, (4, 9)).reshape(127, 127)
        other = r(levels, corr, (4, 10)).reshape(127, 127)
    kernel = 2.0 * torch.arange(225, dtype=torch.float32).reshape(15, 15)
    i31, i61, i127 = (torch.arange(n) * m // n for n, m in ((31, 15), (61, 31), (127, 61)))
    want = kernel[i31][:, i31][i61][:, i61][i127][:, i127]
    assert torch.equal(out, want)
    assert torch.equal(other, torch.zeros(127, 127))  # that cell's correlation is 0
