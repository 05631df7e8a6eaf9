"""The official release layouts of the paper's four datasets, as small fixtures, and the commands of
docs/reproduce.md on them: the loaders read each layout, and `pvtpp bench eval` scores official
raw-result pickles (vanilla and predictive) from them with hand-checkable numbers."""

import json
import pickle

import numpy as np
import pytest

from pvtpp.cli import main
from pvtpp.data.formats import detect_format, open_dataset

N = 6  # frames per sequence


def _gt(seed):
    rng = np.random.default_rng(seed)
    x = 40 + np.cumsum(rng.uniform(1, 3, N))
    return np.stack([x, np.full(N, 30.0), np.full(N, 20.0), np.full(N, 16.0)], axis=1)


def _write(path, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(",".join(f"{v:g}" for v in r) + "\n" for r in rows))


def _images(folder, n, name="{:06d}.jpg"):
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cv2.imwrite(str(folder / name.format(i + 1)), np.full((64, 96, 3), 10 * i, np.uint8))


def _dataset(kind, root):
    """The official layout of ``kind``: (root, {video: gt}, raw-file stem per video)."""
    gts = {}
    if kind == "dtb70":  # <video>/groundtruth_rect.txt, <video>/img/00001.jpg
        for i, v in enumerate(["Animal1", "BMX2"]):
            gts[v] = _gt(i)
            _write(root / v / "groundtruth_rect.txt", gts[v])
            _images(root / v / "img", N, "{:05d}.jpg")
        return gts, {v: v for v in gts}
    if kind == "uavdt":  # anno/<video>_gt.txt; raw results are named after the annotation file
        for i, v in enumerate(["S0101", "S0306"]):
            gts[v] = _gt(i)
            _write(root / "anno" / f"{v}_gt.txt", gts[v])
            _images(root / "data_seq" / v, N, "img{:06d}.jpg")
        _write(root / "anno" / "att" / "S0101_att.txt", [[0, 1, 0, 1, 0, 0, 0, 0]])
        return gts, {v: f"{v}_gt" for v in gts}
    if kind == "uav20l":  # the UAV123 release: anno/UAV20L/<video>.txt, data_seq/UAV20L/<video>/
        for i, v in enumerate(["bike1", "person7"]):
            gts[v] = _gt(i)
            _write(root / "anno" / "UAV20L" / f"{v}.txt", gts[v])
            _images(root / "data_seq" / "UAV20L" / v, N)
        return gts, {v: v for v in gts}
    # uav123: split sequences (bird1_1, bird1_2) beside a whole one, attribute flags per sequence;
    # the release keeps the split sequences' frames in one folder per source video (data_seq/UAV123/bird1/)
    for i, v in enumerate(["bird1_1", "bird1_2", "car1"]):
        gts[v] = _gt(i)
        _write(root / "anno" / "UAV123" / f"{v}.txt", gts[v])
        _write(root / "anno" / "UAV123" / "att" / f"{v}.txt", [[1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, i % 2]])
    _images(root / "data_seq" / "UAV123" / "bird1", 3 * N)
    _images(root / "data_seq" / "UAV123" / "car1", N)
    return gts, {v: v for v in gts}


def _vanilla(gt, lag):
    """An official vanilla pickle: the tracker processes every frame, output i (exact) at
    (i + lag) / 30, frame 0 is the init box at t = 0."""
    t = [0.0] + [(i + lag) / 30 for i in range(1, N)]
    return {
        "results_raw": [list(map(float, b)) for b in gt],
        "timestamps": t,
        "input_fidx": list(range(N)),
        "runtime": [0.01] * N,
    }


def _predictive(gt):
    """An official predictive pickle: tracker outputs late (1.5 frames), and exact forecasts made
    before each frame's time (``boxes_eva`` / ``time`` as ``update_pred`` stores them)."""
    raw = _vanilla(gt, 1.5)
    return {
        "results_raw_t": raw["results_raw"],
        "timestamps_t": raw["timestamps"],
        "input_fidx_t": raw["input_fidx"],
        "runtime_all": raw["runtime"],
        "eta": 0,
        "results_raw_p": {
            "boxes_eva": {str(i): list(map(float, gt[i])) for i in range(1, N)},
            "time": {str(i): (i - 0.5) / 30 for i in range(1, N)},
            "boxes_co": {},
        },
    }


@pytest.mark.parametrize("kind", ["dtb70", "uavdt", "uav20l", "uav123"])
def test_official_layout_loads_and_official_pickles_score(tmp_path, kind):
    root = tmp_path / kind.upper()
    gts, stems = _dataset(kind, root)
    fmt = detect_format(root) if kind != "uav20l" else "uav20l"
    assert fmt == kind
    ds = open_dataset(root, fmt)
    assert ds.names() == sorted(gts)
    for v, gt in gts.items():
        np.testing.assert_allclose(ds[v].gt_xywh, gt, rtol=1e-5)
        if not v.startswith("bird1_"):
            assert ds[v].frame(N - 1).shape == (64, 96, 3)
    if kind == "uav123":
        assert ds["bird1_1"].attributes == {"SV", "FM"} and ds["bird1_2"].attributes == {"SV", "FM", "SOB"}
        # a split sequence's frame range is not in the release's folders: scored, but not re-run
        # (docs/reproduce.md: the e-LAE layout, one image folder per split sequence)
        assert ds["bird1_1"].frames is None and ds["bird1_2"].frames is None
    if kind == "uavdt":
        assert ds["S0101"].attributes == {"CR", "SO"}
    # the release's raw results: results_rt_raw/<dataset>/<tracker>/<video>.pkl
    raw = tmp_path / "results_rt_raw" / kind
    for v, gt in gts.items():
        for tracker, obj in (("Vanilla_late", _vanilla(gt, 1.5)), ("PVT_pp", _predictive(gt))):
            (raw / tracker).mkdir(parents=True, exist_ok=True)
            (raw / tracker / f"{stems[v]}.pkl").write_bytes(pickle.dumps(obj))
    out = tmp_path / "r.json"
    args = ["bench", "eval", "--gt", str(root), "--raw", str(raw), "--out", str(out), "--sigmas", "0"]
    if kind == "uav20l":
        args += ["--format", "uav20l"]
    assert main(args) == 0
    report = json.loads(out.read_text())
    text = json.dumps(report)
    assert "Vanilla_late" in text and "PVT_pp" in text
    rows = {r["tracker"]: r for r in _csv_rows(out.with_suffix(".csv")) if r["subset"] == "ALL"}
    # exact boxes: IoU 1 beats 20 of the 21 thresholds (not 1.0), so a frame with its own box scores
    # 20/21; the late vanilla tracker has frame i's box only for frame 0 at σ = 0 (the others get
    # the previous frame's), the forecasts of the predictive one cover every frame
    assert float(rows["PVT_pp"]["AUC@La0"]) == pytest.approx(20 / 21, abs=1e-4)
    assert float(rows["PVT_pp"]["DP@La0"]) == pytest.approx(1.0)
    assert float(rows["Vanilla_late"]["AUC@La0"]) < float(rows["PVT_pp"]["AUC@La0"])
    # the pairing in the official rt_eva_new.py layout: <tracker>/<sigma>/<video>.txt
    pair = ["bench", "pair", "--gt", str(root), "--raw", str(raw), "--out", str(tmp_path / "pair")]
    assert main(pair + ["--sigmas", "0"] + (["--format", "uav20l"] if kind == "uav20l" else [])) == 0
    v = sorted(gts)[0]
    rows = np.loadtxt(tmp_path / "pair" / "PVT_pp" / "0.0" / f"{v}.txt", delimiter=",")
    np.testing.assert_allclose(rows, gts[v], rtol=1e-6)


def _csv_rows(path):
    import csv

    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_official_release_checkpoint_runs_from_the_command_line(tmp_path):
    """`pvtpp bench run` with an official-layout RPN_Mob_MV-style file (random weights here) as both
    the tracker's and the predictor's checkpoint: the tracker part and the predictor part load."""
    import torch

    from pvtpp.models.predictors import JointPredictorNet
    from pvtpp.trackers.siamrpn import SiamRPNTracker

    torch.manual_seed(0)
    tracker = SiamRPNTracker.mobilev2()
    state = {k: v for k, v in tracker.model.state_dict().items()}
    state |= {f"predictor.{k}": v for k, v in JointPredictorNet().state_dict().items()}
    ckpt = tmp_path / "RPN_Mob_MV.pth"
    torch.save({"epoch": 280, "state_dict": state, "optimizer": {}}, ckpt)
    root = tmp_path / "DTB70"
    _dataset("dtb70", root)
    out = tmp_path / "raw"
    args = [
        "bench", "run", "--dataset", str(root), "--sequences", "Animal1",
        "--tracker", "siamrpn-mobilev2-v1", "--tracker-checkpoint", str(ckpt),
        "--predictor", "pvtpp-mv", "--predictor-checkpoint", str(ckpt),
        "--latency", "xavier-siamrpn-mobile-v1", "--raw-format", "pkl", "--out", str(out),
        "--name", "rpn_mob_mv",
    ]  # fmt: skip
    assert main(args) == 0
    pkl = out / "rpn_mob_mv" / "Animal1.pkl"
    obj = pickle.loads(pkl.read_bytes())
    assert len(obj["results_raw_t"]) >= 2 and "results_raw_p" in obj
