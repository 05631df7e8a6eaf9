"""pysot state-dict compatibility of the SiamRPN++ models (layouts from tests/fixtures/reference)."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from pvtpp.models.siamrpn import (
    PRESETS,
    CheckpointError,
    SiamRPN,
    base_anchors,
    load_state_dict_strict,
    tracking_anchors,
)

#: the official pysot checkpoints' state-dict layouts (see tests/fixtures/README.md)
REF = Path(__file__).resolve().parents[2] / "fixtures" / "reference"

LAYOUTS = {
    "siamrpn_mobilev2_l234_dwxcorr": "pysot_siamrpn_mobilev2_keys.json",
    "siamrpn_r50_l234_dwxcorr": "pysot_siamrpn_r50_keys.json",
}


def _layout(preset):
    return json.loads((REF / LAYOUTS[preset]).read_text())


def _random_state_dict(layout, seed=0):
    g = torch.Generator().manual_seed(seed)
    sd = {}
    for e in layout["state_dict"]:
        if e["dtype"] == "int64":
            sd[e["key"]] = torch.randint(0, 1000, e["shape"], generator=g, dtype=torch.int64)
        elif e["key"].endswith("running_var"):
            sd[e["key"]] = torch.rand(e["shape"], generator=g) + 0.5
        else:
            sd[e["key"]] = torch.randn(e["shape"], generator=g)
    return sd


@pytest.fixture(scope="module", params=sorted(LAYOUTS))
def case(request):
    preset = request.param
    layout = _layout(preset)
    return preset, layout, SiamRPN(PRESETS[preset]), _random_state_dict(layout)


def test_model_has_exactly_the_official_keys_and_shapes(case):
    _preset, layout, model, _ = case
    own = {k: list(v.shape) for k, v in model.state_dict().items()}
    ref = {e["key"]: e["shape"] for e in layout["state_dict"]}
    assert own == ref
    assert sum(p.numel() for p in model.parameters()) == layout["num_params"]


@pytest.mark.parametrize("wrap", ["flat", "state_dict", "module", "pvtpp_release"])
def test_random_official_tensors_load_strictly_and_round_trip(case, wrap):
    _, _, model, sd = case
    if wrap == "flat":
        obj = sd
    elif wrap == "state_dict":
        obj = {"state_dict": sd, "epoch": 3}
    elif wrap == "module":
        obj = {f"module.{k}": v for k, v in sd.items()}
    else:  # PVT++ release: wrapped, with predictor tensors next to the tracker's
        obj = {
            "epoch": 280,
            "state_dict": {**sd, "predictor.head.weight": torch.zeros(32, 32)},
            "optimizer": {},
        }
    load_state_dict_strict(model, obj)
    back = model.state_dict()
    assert set(back) == set(sd)
    for k, v in sd.items():
        assert torch.equal(back[k], v), k


def test_wrong_shape_fails_naming_the_key(case):
    _, _, model, sd = case
    bad = dict(sd)
    bad["neck.downsample3.downsample.0.weight"] = torch.zeros(256, 7, 1, 1)
    with pytest.raises(CheckpointError, match=r"neck\.downsample3\.downsample\.0\.weight.*\[256, 7, 1, 1\]"):
        load_state_dict_strict(model, bad, where="bad.pth")


def test_missing_and_unexpected_keys_are_named(case):
    _, _, model, sd = case
    bad = dict(sd)
    del bad["rpn_head.rpn4.loc.head.3.bias"]
    bad["rpn_head.rpn9.extra"] = torch.zeros(1)
    with pytest.raises(CheckpointError) as err:
        load_state_dict_strict(model, bad, where="bad.pth")
    msg = str(err.value)
    assert "bad.pth" in msg and "rpn_head.rpn4.loc.head.3.bias" in msg and "rpn_head.rpn9.extra" in msg


def test_non_finite_and_non_tensor_values_are_rejected():
    model = SiamRPN(PRESETS["siamrpn_tiny"])
    sd = {k: v.clone() for k, v in model.state_dict().items()}
    sd["neck.downsample.downsample.1.weight"][0] = float("nan")
    with pytest.raises(CheckpointError, match="neck.downsample.downsample.1.weight.*non-finite"):
        load_state_dict_strict(model, sd)
    with pytest.raises(CheckpointError, match="not a tensor"):
        load_state_dict_strict(model, {"backbone.layer0.0.weight": [1, 2, 3]})
    with pytest.raises(CheckpointError, match="expected a state dict"):
        load_state_dict_strict(model, [1, 2])


def test_feature_shapes_match_pysot(case):
    preset, layout, model, sd = case
    load_state_dict_strict(model, sd)
    model.eval()
    with torch.no_grad():
        z = model.backbone(torch.rand(1, 3, 127, 127) * 255)
        x = model.backbone(torch.rand(1, 3, 255, 255) * 255)
        zf, xf = model.neck(z), model.neck(x)
        cls, loc = model.rpn_head(zf, xf)
    shapes = layout["feature_shapes_eval"]
    assert [list(t.shape) for t in z] == shapes["backbone(z 1x3x127x127)"]
    assert [list(t.shape) for t in x] == shapes["backbone(x 1x3x255x255)"]
    assert [list(t.shape) for t in zf] == shapes["neck(zf) (center crop 7x7 when W<20)"]
    assert [list(t.shape) for t in xf] == shapes["neck(xf)"]
    assert list(cls.shape) == shapes["rpn cls"] and list(loc.shape) == shapes["rpn loc"]
    if preset.startswith("siamrpn_mobilev2"):  # N(0, 1) weights overflow float32 through ResNet-50's depth
        assert torch.isfinite(cls).all() and torch.isfinite(loc).all()


def test_checkpoint_file_through_load_tracker(tmp_path):
    import pvtpp

    layout = _layout("siamrpn_mobilev2_l234_dwxcorr")
    sd = _random_state_dict(layout, seed=4)
    path = tmp_path / "model.pth"
    torch.save({"state_dict": {f"module.{k}": v for k, v in sd.items()}}, path)
    tracker = pvtpp.load_tracker("siamrpn-mobilev2", checkpoint=path)
    got = tracker.model.state_dict()
    assert all(torch.equal(got[k], v) for k, v in sd.items())
    assert tracker.config.track.penalty_k == 0.04 and tracker.config.track.window_influence == 0.4
    assert tracker.config.track.lr == 0.5


def test_non_weights_pickle_is_refused(tmp_path):
    import pickle

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    path = tmp_path / "evil.pth"
    path.write_bytes(pickle.dumps({"state_dict": Evil()}))
    import pvtpp

    with pytest.raises(CheckpointError, match="evil.pth"):
        pvtpp.load_tracker("siamrpn-mobilev2", checkpoint=path)


def test_anchors_as_pysot_generates_them():
    a = base_anchors(PRESETS["siamrpn_mobilev2_l234_dwxcorr"].anchor)
    np.testing.assert_array_equal(
        a,
        np.array(
            [
                [-52, -16, 52, 16],
                [-44, -20, 44, 20],
                [-32, -32, 32, 32],
                [-20, -40, 20, 40],
                [-16, -48, 16, 48],
            ],
            np.float32,
        ),
    )
    t = tracking_anchors(PRESETS["siamrpn_mobilev2_l234_dwxcorr"].anchor, 25)
    assert t.shape == (3125, 4)
    # row a*625 + y*25 + x: anchor a at cell (x, y), centred on the search centre at (12, 12)
    np.testing.assert_array_equal(t[0], [-96, -96, 104, 32])
    np.testing.assert_array_equal(t[2 * 625 + 12 * 25 + 12], [0, 0, 64, 64])
    np.testing.assert_array_equal(t[4 * 625 + 3 * 25 + 24], [96, -72, 32, 96])


def test_rpn_head_averages_levels_and_r50_weights_them():
    from pvtpp.models.rpn import MultiRPN, xcorr_depthwise

    x, k = torch.randn(2, 3, 9, 9), torch.randn(2, 3, 3, 3)
    out = xcorr_depthwise(x, k)
    ref = torch.stack(
        [
            torch.stack(
                [
                    torch.nn.functional.conv2d(x[b : b + 1, c : c + 1], k[b : b + 1, c : c + 1])[0, 0]
                    for c in range(3)
                ]
            )
            for b in range(2)
        ]
    )
    torch.testing.assert_close(out, ref)
    torch.manual_seed(0)
    head = MultiRPN(5, [8, 8], weighted=True).eval()
    with torch.no_grad():
        head.cls_weight.copy_(torch.tensor([0.0, 1.0]))
        zf, xf = [torch.randn(1, 8, 7, 7) for _ in range(2)], [torch.randn(1, 8, 31, 31) for _ in range(2)]
        cls, _ = head(zf, xf)
        c2, _ = head.rpn2(zf[0], xf[0])
        c3, _ = head.rpn3(zf[1], xf[1])
    w = torch.softmax(torch.tensor([0.0, 1.0]), 0)
    torch.testing.assert_close(cls, c2 * w[0] + c3 * w[1])
