"""Where a flown mission's CLE comes from: latency, image motion, or the tracker itself.

For each run directory (``mission run`` / ``compare`` / ``demo`` output) it prints the mission's
scored CLE (the e-LAE pairing of ``missions.report``, forecasts included), DP@20, the ground
truth's image motion per frame, and the *tracker floor*: each processed frame's raw tracker box
against that same frame's ground truth (zero latency). ``scored - floor`` is what latency costs
after whatever the predictor won back; the motion column says how much there was to lose.

Run: ``python benchmarks/closed_loop_breakdown.py out/demo/*@*`` (the docs' closed-loop table
came from ``mission compare missions/library/follow-car.yaml --set duration_s=15 ...`` runs).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from missions.records import read_flight, read_truth
from missions.report import pair_frames
from pvtpp.types import Box


def breakdown(run_dir: Path) -> dict[str, float]:
    s = json.loads((run_dir / "summary.json").read_text())
    lo, hi = s["frames"]["eval_first"], s["frames"]["eval_last"]
    truth = read_truth(run_dir / "ground_truth.jsonl")
    records, forecasts = read_flight(run_dir / "flight_log.jsonl")
    window = [t for t in truth if lo <= t.frame_index <= hi]
    pairs = pair_frames(window, records, Box.from_xywh(s["acquisition"]["box_xywh"]), forecasts)
    cle = np.array([p.cle_px for p in pairs if math.isfinite(p.cle_px)])
    by_frame = {t.frame_index: t for t in truth}
    motion = np.array(
        [
            t.box.center_distance_px(by_frame[t.frame_index - 1].box)
            for t in window
            if t.box is not None
            and by_frame.get(t.frame_index - 1) is not None
            and by_frame[t.frame_index - 1].box is not None
        ]
    )
    floor = np.array(
        [
            r.box.center_distance_px(by_frame[r.frame_index].box)
            for r in records
            if lo <= r.frame_index <= hi
            and r.box is not None
            and by_frame.get(r.frame_index) is not None
            and by_frame[r.frame_index].box is not None
        ]
    )
    return {
        "cle_mean_px": float(cle.mean()),
        "cle_p99_px": float(np.percentile(cle, 99)),
        "dp20": float(np.mean(cle <= 20.0)),
        "motion_median_px": float(np.median(motion)),
        "motion_p99_px": float(np.percentile(motion, 99)),
        "tracker_floor_px": float(floor.mean()),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path, help="mission run directories")
    args = p.parse_args()
    cols = ["cle_mean_px", "cle_p99_px", "dp20", "motion_median_px", "motion_p99_px", "tracker_floor_px"]
    print("| run | " + " | ".join(cols) + " |")
    print("|---|" + "---|" * len(cols))
    for run in args.runs:
        row = breakdown(run)
        print(f"| {run.name} | " + " | ".join(f"{row[c]:.3f}" for c in cols) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
