"""Accuracy of the predictors under e-LAE with an emulated ground-truth-plus-noise tracker.

This is the predictors' own minimal, self-contained evaluation (the project's ``pvtpp bench`` runner
had not landed when it was written). On held-out synthetic trajectories (a seed never used for
training) it emulates, on a virtual clock:

* a tracker that always takes the newest frame when free, with a per-frame latency drawn around a
  mean (45, 71, 166 ms: SiamRPN++ Mobile, SiamMask, SiamRPN++ ResNet on a Jetson Xavier) with
  ±10 % uniform jitter; frame 0 is the init (its box is the ground truth, available at t = 0);
* its output: the ground-truth box of the processed frame plus Gaussian noise whose centre part
  grows with the target's distance from the search centre (the previous output, or the
  predictor's ``pre_forecast`` for predictors that recentre the search region, i.e. the PVT
  dual KF);
* the predictor, updated with every output and asked, when the output is done, for every frame
  up to one frame past the next output's completion (forecasts cost no time here);
* e-LAE pairing for each permitted latency σ ∈ {0, 0.02, …, 1.0}: frame i is scored with the
  output whose completion time is the latest ≤ (i + σ) / 30, using its forecast for frame i when
  i is after the output's frame; AUC (IoU thresholds 0:0.05:1, "iou > thr") and DP (centre
  error ≤ 20 px, centres ``x + (w - 1) / 2``), averaged over sequences, then over σ (mAUC, mDP).

Run (from the repository root):  nice -n 10 python -m benchmarks.accuracy_predictors [--sequences 40] [--seed 2027]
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


def emulate(
    traj: np.ndarray, predictor: Predictor, latency_s: float, rng: np.random.Generator, image_wh=(640, 480)
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[int, np.ndarray]]]:
    """(frames, boxes, t_done, forecasts) of one emulated run on a trajectory (T×4 xywh)."""
    n = len(traj)
    lat = latency_s * rng.uniform(0.9, 1.1, size=n + 2)
    init = Box(*traj[0])
    predictor.reset(init, 0, image_wh)
    frames, boxes, done, forecasts = [0], [traj[0].copy()], [0.0], [{}]
    t = lat[0]
    last = 0
    prev_box = init
    j = 1
    while True:
        f = max(math.floor(t * FPS + 1e-9), last + 1)
        if f >= n:
            break
        t_start = max(t, f / FPS)
        t_done = t_start + lat[j]
        gt = Box(*traj[f])
        hint = predictor.pre_forecast(f) or prev_box
        dist = hint.center_distance_px(gt) if hint is not None else 0.0
        size = math.sqrt(gt.w_px * gt.h_px)
        sc = 0.03 * size + 0.1 * dist
        cx = gt.cx_px + rng.normal(0, sc)
        cy = gt.cy_px + rng.normal(0, sc)
        w = gt.w_px * math.exp(rng.normal(0, 0.03))
        h = gt.h_px * math.exp(rng.normal(0, 0.03))
        box = Box.from_center((cx, cy, w, h))
        predictor.update(TrackResult(f, box, 1.0, t_start, t_done))
        nxt = max(math.floor(t_done * FPS + 1e-9), f + 1)
        next_done = max(t_done, nxt / FPS) + lat[j + 1]
        targets = list(range(f + 1, min(n, math.ceil(next_done * FPS) + 2)))
        fc = {p.target_frame: np.asarray(p.box.to_xywh()) for p in predictor.predict(targets)}
        frames.append(f)
        boxes.append(np.asarray(box.to_xywh()))
        done.append(t_done)
        forecasts.append({int(k): v for k, v in fc.items()})
        prev_box = box
        last, t, j = f, t_done, j + 1
    return np.array(frames), np.array(boxes), np.array(done), forecasts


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


def evaluate(make_predictor, trajs, latency_s: float, seed: int) -> tuple[float, float]:
    auc, dp = [], []
    for i, traj in enumerate(trajs):
        rng = np.random.default_rng([seed, i, round(latency_s * 1000)])
        a, d = score(traj, *emulate(traj, make_predictor(), latency_s, rng))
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


def main(argv: list[str] | None = None) -> int:
    import torch
    from tqdm import tqdm

    from pvtpp.train.trajectories import TrajectoryConfig, make_trajectories

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=40)
    ap.add_argument("--length", type=int, default=300)
    ap.add_argument("--seed", type=int, default=2027, help="held-out trajectory seed (training uses 1)")
    ap.add_argument("--latencies-ms", type=float, nargs="+", default=[45.0, 71.0, 166.0])
    ap.add_argument("--weights", type=Path, default=WEIGHTS)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    trajs = make_trajectories(
        TrajectoryConfig(num_sequences=args.sequences, length_frames=args.length), args.seed
    )
    table = predictors(args.weights)
    results: dict[str, list[tuple[float, float]]] = {}
    for name, make in tqdm(table.items(), desc="predictors"):
        results[name] = [evaluate(make, trajs, ms / 1000.0, args.seed) for ms in args.latencies_ms]
    head = " | ".join(f"{ms:.0f} ms mAUC | {ms:.0f} ms mDP" for ms in args.latencies_ms)
    print(f"| predictor | {head} |")
    print("|---" * (1 + 2 * len(args.latencies_ms)) + "|")
    for name, row in results.items():
        cells = " | ".join(f"{a:.3f} | {d:.3f}" for a, d in row)
        print(f"| {name} | {cells} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
