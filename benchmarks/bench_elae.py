"""e-LAE evaluation speed: vectorised pairing + metrics vs a straightforward per-frame loop.

Workload: 10 trackers x 100 sequences x 1000 frames x 51 σ (half the trackers predictive, with
~2 forecasts per output). The vectorised path (``evaluate_raw``) runs on the full workload; the
per-frame loop (``pair_loop`` plus the toolkit's per-σ success/precision) runs on a subset of
sequences, and the ratio is taken per sequence, both measured in this run. Medians of repeats.

    nice -n 10 python benchmarks/bench_elae.py [--trackers 10 --sequences 100 --frames 1000]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from pvtpp.bench.evaluate import evaluate_raw
from pvtpp.bench.metrics import PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS, centers, iou_xywh
from pvtpp.bench.pairing import default_sigmas, pair, pair_changes, pair_loop
from pvtpp.data.base import Dataset, Sequence
from pvtpp.records.raw import RawSequence


def make_workload(n_trackers: int, n_seq: int, n_frames: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    seqs = []
    for s in range(n_seq):
        steps = rng.normal(0, 2, (n_frames, 2)).cumsum(axis=0) + 200
        wh = np.abs(rng.normal(40, 5, (n_frames, 2)))
        seqs.append(Sequence(f"v{s:03d}", np.column_stack([steps - wh / 2, wh])))
    ds = Dataset("bench", tuple(seqs))
    raws: dict[str, dict[str, RawSequence]] = {}
    for t in range(n_trackers):
        predictive = t % 2 == 1
        per: dict[str, RawSequence] = {}
        for seq in seqs:
            gaps = rng.integers(1, 4, n_frames)
            frames = np.concatenate([[0], np.cumsum(gaps)])
            frames = frames[frames < n_frames]
            done = (frames + rng.uniform(0.1, 0.95, frames.size)) / 30.0
            boxes = seq.gt_xywh[frames] + rng.normal(0, 3, (frames.size, 4))
            boxes[:, 2:] = np.abs(boxes[:, 2:])
            kw = {}
            if predictive:
                based = np.repeat(np.arange(frames.size), 2)
                tgt = frames[based] + np.tile([1, 2], frames.size)
                kw = dict(
                    forecast_target=tgt,
                    forecast_boxes_xywh=np.abs(
                        seq.gt_xywh[np.minimum(tgt, n_frames - 1)] + rng.normal(0, 3, (tgt.size, 4))
                    ),
                    forecast_t_made_s=done[based] + 0.004,
                    forecast_based_on=frames[based],
                )
            per[seq.name] = RawSequence(
                seq.name, f"t{t}", 30.0, frames, done - 0.03, done, boxes, np.ones(frames.size), **kw
            )
        raws[f"t{t}"] = per
    return ds, raws


def loop_eval(ds: Dataset, raws: dict[str, RawSequence], sig: np.ndarray) -> float:
    """Per-frame pairing loop, then the toolkit's per-σ metric calls; returns the mean AUC (checksum)."""
    total = 0.0
    for seq in ds:
        boxes = pair_loop(raws[seq.name], seq.n_frames, sig, 30.0)
        gt = seq.gt_xywh
        n = len(gt)
        for s in range(len(sig)):
            iou = -np.ones(n)
            m = np.sum(gt > 0, axis=1) == 4
            iou[m] = iou_xywh(gt[m], boxes[s][m])
            succ = np.array([np.sum(iou > t) / n for t in SUCCESS_THRESHOLDS])
            gc, pc = centers(gt), centers(boxes[s])
            d = -np.ones(n)
            mc = np.sum(gc > 0, axis=1) == 2
            d[mc] = np.sqrt(np.sum((gc[mc] - pc[mc]) ** 2, axis=1))
            _ = np.array([np.sum(d <= t) / n for t in PRECISION_THRESHOLDS])
            total += succ.mean()
    return total


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trackers", type=int, default=10)
    ap.add_argument("--sequences", type=int, default=100)
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--loop-sequences", type=int, default=5, help="sequences per tracker kind for the loop")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    sig = default_sigmas()
    ds, raws = make_workload(args.trackers, args.sequences, args.frames)

    full = _median_time(lambda: [evaluate_raw(ds, t, r, sig) for t, r in raws.items()], args.repeats)

    sub = ds.subset(ds.names()[: args.loop_sequences])
    kinds = [k for k in ("t0", "t1") if k in raws]  # one vanilla, one predictive
    sub_raws = {k: {v: raws[k][v] for v in sub.names()} for k in kinds}
    vec_sub = _median_time(lambda: [evaluate_raw(sub, k, r, sig) for k, r in sub_raws.items()], args.repeats)
    loop_sub = _median_time(lambda: [loop_eval(sub, r, sig) for r in sub_raws.values()], 1)
    vec_pair = _median_time(
        lambda: [
            pair_changes(r[v], sub[v].n_frames, sig, 30.0) for r in sub_raws.values() for v in sub.names()
        ],
        args.repeats,
    )
    loop_pair = _median_time(
        lambda: [pair_loop(r[v], sub[v].n_frames, sig, 30.0) for r in sub_raws.values() for v in sub.names()],
        1,
    )
    # the two paths agree
    for k, r in sub_raws.items():
        for v in sub.names():
            assert np.array_equal(
                pair(r[v], sub[v].n_frames, sig, 30.0), pair_loop(r[v], sub[v].n_frames, sig, 30.0)
            ), k

    n_sub = len(kinds) * len(sub)
    n_full = args.trackers * args.sequences
    rows = [
        (
            "workload",
            f"{args.trackers} trackers x {args.sequences} seq x {args.frames} frames x {sig.size} σ",
        ),
        ("vectorised eval, full workload [s]", f"{full:.2f}"),
        ("vectorised eval per sequence, full workload [ms]", f"{1000 * full / n_full:.2f}"),
        ("vectorised eval per sequence, loop subset [ms]", f"{1000 * vec_sub / n_sub:.2f}"),
        ("per-frame loop eval per sequence [ms]", f"{1000 * loop_sub / n_sub:.1f}"),
        ("loop eval, full workload (extrapolated) [s]", f"{loop_sub / n_sub * n_full:.0f}"),
        (
            "speed-up, pairing + metrics (per sequence, full workload)",
            f"{(loop_sub / n_sub) / (full / n_full):.0f}x",
        ),
        ("speed-up, pairing + metrics (same subset)", f"{loop_sub / vec_sub:.0f}x"),
        ("speed-up, pairing only (change points vs loop)", f"{loop_pair / vec_pair:.0f}x"),
    ]
    w = max(len(r[0]) for r in rows)
    for name, val in rows:
        print(f"{name.ljust(w)}  {val}")


if __name__ == "__main__":
    main()
