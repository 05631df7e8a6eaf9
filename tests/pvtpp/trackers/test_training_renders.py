"""Training on rendered flights: the export's layout, hard negatives on look-alikes, fine-tuning."""

import csv
import hashlib
import json

import cv2
import numpy as np
import pytest
import torch

from pvtpp.clock import VirtualClock
from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.data.base import DatasetError
from pvtpp.data.renders import load_render_training_set, load_renders
from pvtpp.models.siamrpn import PRESETS, SiamRPN
from pvtpp.registries import DATASETS
from pvtpp.trackers.training import (
    SiamRPNActor,
    TrackerTrainConfig,
    _render_pair,
    save_checkpoint,
    train,
)
from tests.pvtpp.trackers.short_training import short_training

N = 6


def _quarter_search(b):
    """A quarter of the side of the search region (image px) that the tracker crops around ``b``."""
    p = 0.5 * (b.w_px + b.h_px)
    return 0.25 * np.sqrt((b.w_px + p) * (b.h_px + p)) * 255 / 127


def _write_export(root, n_seq=2, lookalike=True):
    """A small export in flight-sim's DTB70 layout (frames.csv, lookalikes.csv, dataset.json)."""
    meta = {"format": "dtb70", "scenario": "fake", "sequences": []}
    for k in range(n_seq):
        seq = generate_sequence(
            10 + k, AerialConfig(width_px=320, height_px=240, n_frames=N, n_distractors=0)
        )
        name = f"fake_{k:03d}"
        d = root / name
        (d / "img").mkdir(parents=True)
        with open(d / "groundtruth_rect.txt", "w") as f:
            for i, (img, b) in enumerate(zip(seq.frames, seq.boxes)):
                cv2.imwrite(str(d / "img" / f"{i + 1:05d}.jpg"), img)
                f.write(f"{b.x_px:.2f},{b.y_px:.2f},{b.w_px:.2f},{b.h_px:.2f}\n")
        with open(d / "frames.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["frame", "t_s", "visibility", "visible_fraction"])
            for i in range(N):
                w.writerow([i + 1, i / 30, 0, 1.0])
        with open(d / "lookalikes.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["frame", "index", "x", "y", "w", "h"])
            for i, b in enumerate(seq.boxes):
                if lookalike:  # a look-alike a quarter of the search region to the right of the target
                    w.writerow([i + 1, 0, b.x_px + _quarter_search(b), b.y_px, b.w_px, b.h_px])
        kind = "car" if k % 2 == 0 else "person"
        meta["sequences"].append({"name": name, "target_kind": kind, "route_type": "waypoints"})
    (root / "dataset.json").write_text(json.dumps(meta))
    return root


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    return _write_export(tmp_path_factory.mktemp("renders"))


def test_the_layout_reads_kinds_visibility_and_look_alikes(export):
    seqs = load_render_training_set(export)
    assert [s.target_kind for s in seqs] == ["car", "person"]
    assert all(len(s.lookalikes) == N and s.lookalikes[2].shape == (1, 4) for s in seqs)
    assert seqs[0].lookalikes[2][0, 0] > seqs[0].sequence.gt_xywh[2, 0] + 10
    assert np.all(seqs[0].visible_fraction == 1.0)
    assert DATASETS.load("sim-renders")(export).sequences[0].n_frames == N
    assert load_renders(export).name


def test_a_folder_that_is_not_an_export_is_refused(tmp_path):
    with pytest.raises(DatasetError, match="not a flight-sim dataset export"):
        load_renders(tmp_path)


def test_a_hard_negative_labels_the_look_alike_background_and_keeps_the_target_positive(export):
    actor = SiamRPNActor(SiamRPN(PRESETS["siamrpn_tiny"]), TrackerTrainConfig())
    seqs = list(load_render_training_set(export))
    cfg = TrackerTrainConfig(source="renders", renders_dir=str(export), hard_negative_prob=1.0)
    rng = np.random.default_rng(3)
    for _ in range(4):
        z, x, cls, _delta, weight = _render_pair(rng, seqs, cfg, actor)
        assert z.shape == (3, 127, 127) and x.shape == (3, 255, 255)
        # the search is centred on the look-alike (within 8 crop px): the anchors there are background
        centre = cls[:, 11:14, 11:14]
        assert (centre == 0).all(), centre
        # the target, a quarter of the search to the left, keeps its positive anchors left of the centre
        pos = np.argwhere(cls == 1)
        assert len(pos) > 0 and (pos[:, 2] < 12).all()
        assert weight.sum() == pytest.approx(1.0, rel=1e-4)


def test_source_options_are_checked():
    with pytest.raises(ValueError, match="source: unknown"):
        TrackerTrainConfig(source="nope")
    with pytest.raises(ValueError, match="renders_dir"):
        TrackerTrainConfig(source="renders")
    with pytest.raises(ValueError, match="renders_fraction"):
        TrackerTrainConfig(renders_fraction=1.5)


def test_fine_tuning_on_renders_starts_from_the_checkpoint_and_records_it(export, tmp_path):
    torch.manual_seed(7)
    init = save_checkpoint(tmp_path / "init.pt", SiamRPN(PRESETS["siamrpn_tiny"]))
    cfg = short_training(
        2,
        n_frames=4,
        n_distractors=0,
        batch_size=4,
        pool_size=1,
        lr=1e-9,
        source="renders",
        renders_dir=str(export),
        renders_fraction=0.75,
        init_checkpoint=str(init),
    )
    out = train(cfg, tmp_path / "tuned.pt", VirtualClock(), progress=False).checkpoint
    got = torch.load(out, weights_only=True)
    start = torch.load(init, weights_only=True)["state_dict"]
    key = "rpn_head.rpn2.cls.head.3.bias"
    # lr 1e-9: the weights are the initial checkpoint's, not a fresh random network's
    torch.testing.assert_close(got["state_dict"][key], start[key], atol=1e-6, rtol=0)
    assert got["train_config"]["source"] == "renders"
    assert got["meta"]["init_checkpoint_sha256"] == hashlib.sha256(init.read_bytes()).hexdigest()
