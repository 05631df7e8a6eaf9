"""Forward latency and MACs of the PVT++ predictor networks, and their cost relative to the tracker.

Measured side by side in one run, on this machine's CPU with 2 torch threads, batch 1, eval mode,
``torch.no_grad``: the median over ``--repeats`` timed calls after a warm-up. Also the full
``predict`` step of the ``pvtpp-m`` predictor (history to boxes) and of ``kf``. The ratio to the
tracker uses the default registered tracker's ``track`` step on a 640×480 frame when a tracker is
registered and loadable (``pvtpp list trackers``), else SiamRPN++ MobileNetV2 with random weights
(the same compute), on a random frame.

Run (from the repository root):  nice -n 10 python -m benchmarks.bench_predictors [--repeats 200] [--threads 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np


def _median_ms(fn, repeats: int, warmup: int = 10) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times)


def _tracker_step_ms(repeats: int, threads: int) -> tuple[str, float] | None:
    import torch

    from pvtpp.registries import TRACKERS

    # the default tracker; SiamRPN++ MobileNetV2 (random weights time the same) if it cannot load
    for tid in ("default", "siamrpn-mobilev2-v1"):
        if tid in TRACKERS:
            try:
                tracker = TRACKERS.load(tid)()
            except Exception as exc:  # a tracker that cannot be built here (e.g. missing weights)
                print(f"# tracker {tid!r} not usable here: {exc}")
                continue
            from pvtpp.types import Box

            rng = np.random.default_rng(0)
            frame = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
            tracker.init(frame, Box(300, 220, 40, 40))
            torch.set_num_threads(threads)
            return tid, _median_ms(
                lambda tracker=tracker, frame=frame: tracker.track(frame), max(10, repeats // 10), warmup=3
            )
    return None


def main(argv: list[str] | None = None) -> int:
    import torch

    from pvtpp import load_predictor
    from pvtpp.models.predictors import JointPredictorNet, MotionPredictorNet, VisualPredictorNet, count_macs
    from pvtpp.types import Box, TrackResult

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    m_in = torch.randn(1, 3, 8)
    z, x = torch.randn(1, 256, 7, 7), torch.randn(1, 3, 256, 31, 31)
    nets = {
        "P_M (motion)": (MotionPredictorNet().eval(), (m_in,)),
        "P_V (visual)": (VisualPredictorNet().eval(), (z, x)),
        "P_MV (joint)": (JointPredictorNet().eval(), (m_in, z, x)),
    }
    rows = []
    for name, (net, inputs) in nets.items():
        with torch.no_grad():
            ms = _median_ms(lambda net=net, inputs=inputs: net(*inputs), args.repeats)
        rows.append((name, count_macs(net, *inputs), ms))

    steps = {}
    for pid in ("pvtpp-m", "kf"):
        pred = load_predictor(pid)
        pred.reset(Box(100, 100, 40, 30), 0, (640, 480))
        state = {"f": 0}

        def one(pred=pred, state=state):
            state["f"] += 1
            f = state["f"]
            pred.update(TrackResult(f, Box(100 + 2 * f % 300, 100, 40, 30), 1.0, f / 30, f / 30))
            pred.predict([f + 1, f + 2, f + 3])

        steps[pid] = _median_ms(one, args.repeats)
    tracker = _tracker_step_ms(args.repeats, args.threads)

    print(f"threads={args.threads}, batch 1, median of {args.repeats} calls")
    t_ms = f" ({tracker[0]}: {tracker[1]:.1f} ms per track step)" if tracker else ""
    print(f"| network | MACs | forward (ms) | share of the tracker step{t_ms} |")
    print("|---|---|---|---|")
    for name, macs, ms in rows:
        share = f"{100 * ms / tracker[1]:.2f} %" if tracker else "no tracker registered"
        print(f"| {name} | {macs / 1e6:.3f} M | {ms:.3f} | {share} |")
    print()
    print("| predictor step (update + predict 3 offsets) | ms | ratio to tracker step |")
    print("|---|---|---|")
    for pid, ms in steps.items():
        ratio = (
            f"{100 * ms / tracker[1]:.2f} % of {tracker[0]} ({tracker[1]:.1f} ms)"
            if tracker
            else "no tracker registered"
        )
        print(f"| {pid} | {ms:.3f} | {ratio} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
