"""The SiamRPN tracking procedure (pysot's), end to end with a tiny randomly initialised network."""

import numpy as np
import pytest
import torch

from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.trackers.siamrpn import SiamRPNTracker, get_subwindow
from pvtpp.types import Box


@pytest.fixture(scope="module")
def seq():
    return generate_sequence(11, AerialConfig(n_frames=12))


def test_tiny_random_siamrpn_runs_end_to_end(seq):
    torch.manual_seed(0)
    tr = SiamRPNTracker.from_preset("siamrpn_tiny")
    assert tr.score_size == 25 and tr.anchors.shape == (25 * 25 * 5, 4) and tr.window.shape == (3125,)
    tr.init(seq.frames[0], seq.boxes[0])
    f = tr.features()
    assert tuple(f.template.shape) == (1, 256, 7, 7) and f.search is None
    h, w = seq.frames[0].shape[:2]
    for frame in seq.frames[1:]:
        out = tr.track(frame)
        assert out.box.is_valid() and 0.0 <= out.score <= 1.0
        assert 0 <= out.box.cx_px <= w and 0 <= out.box.cy_px <= h
        assert 10 <= out.box.w_px <= w and 10 <= out.box.h_px <= h
        f = tr.features()
        assert tuple(f.search.shape) == (1, 256, 31, 31)
        # the features are the network's own neck outputs (no second pass)
        assert f.search is tr.model.xf[-1] and f.template is tr.model.zf[-1]


def test_mobilev2_random_features_have_predictor_shapes(seq):
    torch.manual_seed(1)
    tr = SiamRPNTracker.from_preset("siamrpn_mobilev2_l234_dwxcorr")
    tr.init(seq.frames[0], seq.boxes[0])
    tr.track(seq.frames[1])
    assert tuple(tr.features().template.shape) == (1, 256, 7, 7)
    assert tuple(tr.features().search.shape) == (1, 256, 31, 31)


def test_subwindow_pads_with_channel_mean_and_resizes():
    img = np.zeros((50, 60, 3), np.uint8)
    img[:, :, 2] = 200
    avg = np.array([10.0, 20.0, 30.0])
    crop = get_subwindow(img, np.array([0.0, 0.0]), 21, 21, avg)
    assert crop.shape == (1, 3, 21, 21) and crop.dtype == np.float32
    assert crop[0, :, 0, 0].tolist() == [10.0, 20.0, 30.0]  # outside: padded with the mean
    assert crop[0, :, 20, 20].tolist() == [0.0, 0.0, 200.0]  # inside: the image
    assert get_subwindow(img, np.array([30.0, 25.0]), 127, 40, avg).shape == (1, 3, 127, 127)


def _fake_output(tr, anchor_idx, loc_delta):
    """cls / loc as the network would emit them with all mass on one anchor."""
    a, s = tr.anchor_num, tr.score_size
    cls = torch.zeros(1, 2 * a, s, s)
    k, rem = divmod(anchor_idx, s * s)
    y, x = divmod(rem, s)
    cls[0, :a] = 5.0
    cls[0, a + k, y, x] = 10.0  # foreground logit of that anchor
    cls[0, k, y, x] = -10.0
    loc = torch.zeros(1, 4 * a, s, s)
    tr.model.xf = [torch.zeros(1, 256, 31, 31)]
    for c in range(4):
        loc[0, c * a + k, y, x] = loc_delta[c]
    return {"cls": cls, "loc": loc}


def test_decoding_follows_pysot_penalties_and_size_lr(seq, monkeypatch):
    tr = SiamRPNTracker.from_preset("siamrpn_tiny")
    frame = seq.frames[0]
    tr.init(frame, Box(300, 200, 40, 40))
    cx0, cy0 = tr.center_pos
    # square anchor (index 2) at cell (x=14, y=12): +16 px right of the centre in crop pixels
    idx = 2 * 625 + 12 * 25 + 14
    monkeypatch.setattr(tr.model, "track", lambda x: _fake_output(tr, idx, [0.0, 0.0, np.log(1.25), 0.0]))
    out = tr.track(frame)
    s_z = np.sqrt((40 + 40) * (40 + 40))
    scale_z = 127 / s_z
    # box centre: anchor offset / scale_z
    assert tr.center_pos[0] == pytest.approx(cx0 + 16 / scale_z)
    assert tr.center_pos[1] == pytest.approx(cy0)
    # size: pysot's scale / ratio penalty and lr smoothing
    pw, ph = 64 * 1.25, 64.0
    sz = lambda w, h: np.sqrt((w + (w + h) / 2) * (h + (w + h) / 2))  # noqa: E731
    s_c = max(sz(pw, ph) / sz(40 * scale_z, 40 * scale_z), sz(40 * scale_z, 40 * scale_z) / sz(pw, ph))
    r_c = max(1.0 / 1.25, 1.25)
    penalty = np.exp(-(r_c * s_c - 1) * 0.04)
    score = 1 / (1 + np.exp(-20.0))
    lr = penalty * score * 0.5
    assert out.box.w_px == pytest.approx(40 * (1 - lr) + pw / scale_z * lr)
    assert out.box.h_px == pytest.approx(40 * (1 - lr) + ph / scale_z * lr)
    assert out.score == pytest.approx(score)


def test_bad_inputs_are_reported(seq):
    tr = SiamRPNTracker.from_preset("siamrpn_tiny")
    with pytest.raises(RuntimeError, match="before init"):
        tr.track(seq.frames[0])
    with pytest.raises(ValueError, match="H x W x 3 uint8"):
        tr.init(seq.frames[0].astype(np.float32), seq.boxes[0])
    with pytest.raises(ValueError, match="invalid box"):
        tr.init(seq.frames[0], Box(1, 2, float("nan"), 3))
