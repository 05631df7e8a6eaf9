"""Training pieces: anchor targets, loss, a short run that learns, atomic checkpoints."""

import numpy as np
import pytest
import torch

from pvtpp.clock import VirtualClock
from pvtpp.models.siamrpn import PRESETS, CheckpointError, SiamRPN
from pvtpp.trackers.siamrpn import SiamRPNTracker
from pvtpp.trackers.training import SiamRPNActor, TrackerTrainConfig, save_checkpoint, train
from tests.pvtpp.trackers.short_training import short_training


@pytest.fixture(scope="module")
def actor():
    return SiamRPNActor(SiamRPN(PRESETS["siamrpn_tiny"]), TrackerTrainConfig())


def test_anchor_targets_mark_overlapping_anchors_and_decode_to_the_box(actor):
    rng = np.random.default_rng(0)
    box = np.array([140.0, 120.0, 60.0, 64.0])  # cx, cy, w, h in the 255 crop
    cls, delta, weight = actor.targets(box, rng)
    assert cls.shape == (5, 25, 25) and delta.shape == (4, 5, 25, 25)
    pos = np.argwhere(cls == 1)
    assert 1 <= len(pos) <= 16 and (cls == 0).sum() == 64 - 16
    assert weight.sum() == pytest.approx(1.0, rel=1e-4)
    for a, y, x in pos:
        cx, cy, w, h = actor.anchor_center[:, a, y, x]
        dec = [
            delta[0, a, y, x] * w + cx,
            delta[1, a, y, x] * h + cy,
            np.exp(delta[2, a, y, x]) * w,
            np.exp(delta[3, a, y, x]) * h,
        ]
        np.testing.assert_allclose(dec, box, rtol=1e-4)
        assert abs(cx - 140) <= 16 and abs(cy - 120) <= 16
    # the square anchor at the centre cell sits at the crop centre (pysot's AnchorTarget grid)
    np.testing.assert_array_equal(actor.anchor_center[:, 2, 12, 12], [127, 127, 64, 64])
    neg_cls, _, neg_w = actor.targets(None, rng)
    assert (neg_cls == 1).sum() == 0 and (neg_cls == 0).sum() == 16 and neg_w.sum() == 0


def test_short_training_stops_where_told_and_writes_a_loadable_checkpoint(tmp_path):
    cfg = short_training(8, n_frames=6, n_distractors=1, stop_at_step=6, batch_size=3, pool_size=2, lr=3e-3)
    out = tmp_path / "w" / "tiny.pt"
    res = train(cfg, out, VirtualClock(), progress=False)
    assert res.steps_done == 6 and np.isfinite(res.final_loss) and out.is_file()
    assert not list(out.parent.glob(".*tmp*"))  # atomic: no temp file left behind
    tr = SiamRPNTracker.from_checkpoint(out)
    obj = torch.load(out, weights_only=True)
    assert (
        obj["meta"]["steps_done"] == 6
        and obj["train_config"]["steps"] == 8
        and obj["config"]["neck"]["out_channels"] == [256]
    )
    assert torch.equal(
        tr.model.state_dict()["rpn_head.rpn2.cls.head.3.bias"],
        obj["state_dict"]["rpn_head.rpn2.cls.head.3.bias"],
    )


def test_loss_decreases_when_fitting_one_batch():
    torch.manual_seed(0)
    model = SiamRPN(PRESETS["siamrpn_tiny"]).train()
    actor = SiamRPNActor(model, TrackerTrainConfig())
    rng = np.random.default_rng(1)
    g = torch.Generator().manual_seed(0)
    z, x = torch.rand(2, 3, 127, 127, generator=g) * 255, torch.rand(2, 3, 255, 255, generator=g) * 255
    tg = [actor.targets(np.array([127.0, 127.0, 50.0, 40.0]), rng) for _ in range(2)]
    batch = {
        "template": z,
        "search": x,
        "cls": torch.from_numpy(np.stack([t[0] for t in tg])),
        "delta": torch.from_numpy(np.stack([t[1] for t in tg])),
        "weight": torch.from_numpy(np.stack([t[2] for t in tg])),
    }
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    first = None
    for _ in range(6):
        loss, parts = actor.loss(batch)
        first = parts["total"] if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert actor.loss(batch)[1]["total"] < 0.7 * first


def test_checkpoint_without_config_is_refused(tmp_path):
    path = tmp_path / "plain.pt"
    torch.save({"state_dict": SiamRPN(PRESETS["siamrpn_tiny"]).state_dict()}, path)
    with pytest.raises(CheckpointError, match="no 'config'"):
        SiamRPNTracker.from_checkpoint(path)
    model = SiamRPN(PRESETS["siamrpn_tiny"])
    p2 = save_checkpoint(tmp_path / "c.pt", model)
    obj = torch.load(p2, weights_only=True)
    obj["config"]["neck"]["bogus"] = 1
    torch.save(obj, p2)
    with pytest.raises(CheckpointError, match="neck.bogus"):
        SiamRPNTracker.from_checkpoint(p2)
