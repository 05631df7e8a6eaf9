"""Accuracy of the predictors under e-LAE with the ground-truth-plus-noise tracker.

This is the predictors' own minimal, self-contained evaluation loop (the project's ``pvtpp bench``
runner had not landed when it was written); it uses the project's pieces: held-out sequences of
``pvtpp.data.synthetic`` (a seed never used for training), the ``gt-noise`` oracle tracker
(default noise: centre 0.03, size 0.03, drift 0.01) and the Jetson Xavier latency profiles
(``xavier-siamrpn-mobile-v1`` ~45 ms, ``xavier-siammask-v1`` ~71 ms, ``xavier-siamrpn-r50-v1``
~166 ms per frame, 5 % jitter). On a virtual timeline:

* the tracker always takes the newest frame when free; frame 0 is the init (its box, the ground
  truth, counts as available at t = 0);
* after each output the predictor (any but ``none``) is updated and runs serially, costing the
  profile's predictor latency (5 ms) on the tracker's timeline, as on board; its forecasts, for
  every frame up to one past the next output's completion, are available when it finishes;
* e-LAE pairing for each permitted latency σ ∈ {0, 0.02, …, 1.0}: frame i is scored with the
  latest output available at (i + σ) / 30, using its forecast for frame i when i is after the
  output's frame; AUC (IoU thresholds 0:0.05:1, "iou > thr") and DP (centre error ≤ 20 px,
  centres ``x + (w - 1) / 2``), averaged over sequences, then over σ (mAUC, mDP).

The gt-noise tracker has no search region, so the dual KF's pre-forecaster cannot help it here:
``pvt-dual-kf`` scores as ``kf``.

Run (from the repository root):  nice -n 10 python -m benchmarks.accuracy_predictors
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from pvtpp.predictors.base import Predictor
from pvtpp.types import Box, TrackResult

FPS = 30.0
SIGMAS = np.round(np.arange(0.0, 1.0 + 1e-9, 0.02), 2)
WEIGHTS = Path(__file__).resolve().parent.parent / "pvtpp" / "predictors" / "weights"


def emulate(seq, predictor: Predictor, profile, seed: int):
    """(frames, boxes, t_available, forecasts) of one emulated run on a sequence."""
    from pvtpp.trackers.gt_noise import GtNoiseConfig, GtNoiseTracker

    traj = seq.gt_xywh
    n = len(traj)
    lat = profile.sampler(seed)
    tracker = GtNoiseTracker(traj, GtNoiseConfig(seed=seed))
    init = Box(*traj[0])
    tracker.set_frame_index(0)
    tracker.init(None, init)
    predictor.reset(init, 0, seq.image_size_px)
    uses_predictor = predictor.name != "none"
    frames, boxes, avail, forecasts = [0], [traj[0].copy()], [0.0], [{}]
    t = lat.init_s()
    last = 0
    while True:
        f = max(math.floor(t * FPS + 1e-9), last + 1)
        if f >= n:
            break
        t_start = max(t, f / FPS)
        tracker.set_frame_index(f)
        out = tracker.track(None)
        t_done = t_start + lat.track_s()
        predictor.update(TrackResult(f, out.box, out.score, t_start, t_done))
        t_ready = t_done + (lat.predictor_s() if uses_predictor else 0.0)
        nxt = max(math.floor(t_ready * FPS + 1e-9), f + 1)
        next_done = max(t_ready, nxt / FPS) + 1.2 * profile.track.nominal_ms / 1000.0
        targets = list(range(f + 1, min(n, math.ceil(next_done * FPS) + 2)))
        fc = {int(p.target_frame): np.asarray(p.box.to_xywh()) for p in predictor.predict(targets)}
        frames.append(f)
        boxes.append(np.asarray(out.box.to_xywh()))
        avail.append(t_ready)
        forecasts.append(fc)
        last, t = f, t_ready
    return np.array(frames), np.array(boxes), np.array(avail), forecasts


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    x1 = np.maximum(a[:, 0], b[:, 0])
    y1 = np.maximum(a[:, 1], b[:, 1])
    x2 = np.minimum(a[:, 0] + a[:, 2], b[:, 0] + b[:, 2])
    y2 = np.minimum(a[:, 1] + a[:, 3], b[:, 1] + b[:, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    union = a[:, 2] * a[:, 3] + b[:, 2] * b[:, 3] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def score(traj: np.ndarray, frames, boxes, done, forecasts) -> tuple[np.ndarray, np.ndarray]:
    """Per-σ AUC and DP of one run."""
    n = len(traj)
    thr = np.arange(0, 1.05, 0.05)
    aucs, dps = [], []
    centre = lambda b: b[:, :2] + (b[:, 2:] - 1) / 2  # noqa: E731
    for sigma in SIGMAS:
        tq = (np.arange(n) + sigma) / FPS
        js = np.searchsorted(done, tq + 1e-12, side="right") - 1
        pred = np.empty((n, 4))
        for i, j in enumerate(js):
            pred[i] = forecasts[j].get(i, boxes[j]) if i > frames[j] else boxes[j]
        iou = _iou(pred, traj)
        aucs.append(np.mean([(iou > t).mean() for t in thr]))
        err = np.linalg.norm(centre(pred) - centre(traj), axis=1)
        dps.append((err <= 20).mean())
    return np.array(aucs), np.array(dps)


def evaluate(make_predictor, dataset, profile, seed: int) -> tuple[float, float]:
    auc, dp = [], []
    for i, seq in enumerate(dataset):
        a, d = score(seq.gt_xywh, *emulate(seq, make_predictor(), profile, seed + i))
        auc.append(a)
        dp.append(d)
    return float(np.mean(auc)), float(np.mean(dp))


def predictors(weights: Path) -> dict[str, object]:
    from pvtpp import load_predictor

    table = {
        "none": lambda: load_predictor("none"),
        "kf": lambda: load_predictor("kf"),
        "pvt-dual-kf": lambda: load_predictor("pvt-dual-kf"),
        "kf-learned": lambda: load_predictor("kf-learned"),
        "pvtpp-m": lambda: load_predictor("pvtpp-m"),
    }
    raw = weights / "pvtpp_m_raw.pt"
    if raw.exists():
        table["pvtpp-m (raw motion, ablation)"] = lambda: load_predictor(raw)
    return table


PROFILES = ["xavier-siamrpn-mobile-v1", "xavier-siammask-v1", "xavier-siamrpn-r50-v1"]


def main(argv: list[str] | None = None) -> int:
    import torch
    from tqdm import tqdm

    from pvtpp.bench.latency import resolve_profile
    from pvtpp.data.synthetic import make_synthetic

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=40)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--seed", type=int, default=2027, help="held-out synthetic seed (training uses others)")
    ap.add_argument("--profiles", nargs="+", default=PROFILES)
    ap.add_argument("--weights", type=Path, default=WEIGHTS)
    ap.add_argument("--only", nargs="*", help="evaluate only these predictor names")
    ap.add_argument("--checkpoint", action="append", default=[], metavar="NAME=PATH", help="also evaluate")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    dataset = make_synthetic(n_sequences=args.sequences, n_frames=args.frames, seed=args.seed)
    profiles = [resolve_profile(p) for p in args.profiles]
    table = predictors(args.weights)
    for item in args.checkpoint:
        label, _, path = item.partition("=")
        table[label] = lambda path=path: __import__("pvtpp").load_predictor(path)
    if args.only:
        table = {k: v for k, v in table.items() if k in args.only}
    results: dict[str, list[tuple[float, float]]] = {}
    for name, make in tqdm(table.items(), desc="predictors"):
        results[name] = [evaluate(make, dataset, prof, args.seed) for prof in profiles]
    head = " | ".join(f"{p.track.nominal_ms:.0f} ms mAUC | mDP" for p in profiles)
    print(
        f"held-out pvtpp.data.synthetic: {args.sequences} sequences x {args.frames} frames, seed {args.seed}"
    )
    print(f"| predictor | {head} |")
    print("|---" * (1 + 2 * len(profiles)) + "|")
    for name, row in results.items():
        cells = " | ".join(f"{a:.3f} | {d:.3f}" for a, d in row)
        print(f"| {name} | {cells} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
