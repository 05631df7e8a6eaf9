"""Per-frame ``track`` latency (median, p90) and FPS of each tracker at 640x480, side by side.

    MAVLINK20=1 .venv/bin/python benchmarks/bench_trackers.py [--frames 40] [--threads 1] [--trackers ID ...]

All trackers run on the same synthetic aerial sequence in one process, frame by frame in turn
(round robin); untrained pysot ids (no checkpoint) are randomly initialised, which does not change
their cost.
"""

from __future__ import annotations

import argparse
import logging

import numpy as np


def main() -> int:
    import cv2
    import torch

    from pvtpp.clock import MonotonicClock
    from pvtpp.data.aerial import AerialConfig, generate_sequence
    from pvtpp.trackers import load_tracker
    from pvtpp.trackers.opencv import TrackerUnavailableError

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=40, help="tracked frames per tracker")
    p.add_argument("--threads", type=int, default=1, help="torch / OpenCV threads")
    p.add_argument(
        "--trackers",
        nargs="+",
        default=[
            "siamrpn-tiny",
            "siamrpn-tiny-onnx",
            "siamrpn-mobilev2",
            "siamrpn-r50",
            "opencv-mil",
            "opencv-kcf",
            "opencv-csrt",
            "opencv-mosse",
        ],
    )
    args = p.parse_args()
    logging.basicConfig(level=logging.ERROR)
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    torch.manual_seed(0)
    clock = MonotonicClock()
    seq = generate_sequence(0, AerialConfig(width_px=640, height_px=480, n_frames=args.frames + 1))
    print(
        f"640x480, {args.frames} frames, {args.threads} thread(s), torch {torch.__version__}, cv2 {cv2.__version__}"
    )
    print(f"{'tracker':<20} {'median ms':>10} {'p90 ms':>8} {'FPS':>7} {'init ms':>8}")
    trackers, init_ms = {}, {}
    for tid in args.trackers:
        try:
            trackers[tid] = load_tracker(tid)
        except TrackerUnavailableError:
            print(f"{tid:<20} {'(not in this cv2 build)':>36}")
            continue
        t0 = clock.now_s()
        trackers[tid].init(seq.frames[0], seq.boxes[0])
        init_ms[tid] = (clock.now_s() - t0) * 1000
    # round robin: every tracker tracks frame i before any tracks frame i + 1, so load changes on
    # a shared machine hit all trackers alike and the ratios stay comparable
    times: dict[str, list[float]] = {tid: [] for tid in trackers}
    for f in seq.frames[1:]:
        for tid, tr in trackers.items():
            t0 = clock.now_s()
            tr.track(f)
            times[tid].append(clock.now_s() - t0)
    for tid, t in times.items():
        ms = np.array(t[2:] if len(t) > 4 else t) * 1000  # drop warm-up frames
        med, p90 = float(np.median(ms)), float(np.percentile(ms, 90))
        print(f"{tid:<20} {med:10.1f} {p90:8.1f} {1000 / med:7.1f} {init_ms[tid]:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
