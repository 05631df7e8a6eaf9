"""``flight-sim render``: a video of what a camera chasing the target sees, with the ground-truth box drawn.

The camera is scripted (:class:`flight_sim.scene.chase.ChaseCamera`), not flown by the autopilot.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flight_sim.scene.cli_scenario import add_scenario_arguments, scenario_from_args


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("render", help="render a scenario to a video with the ground-truth box drawn")
    add_scenario_arguments(p, seed_help="world seed (default: the scenario's)")
    p.add_argument("--out", required=True, help="output video file (.mp4 or .avi)")
    p.add_argument("--start", type=float, default=0.0, help="start time in seconds")
    p.add_argument("--duration", type=float, default=None, help="seconds to render (default: the scenario's)")
    p.add_argument("--behind", type=float, default=20.0, help="chase distance behind the target, m")
    p.add_argument("--altitude", type=float, default=25.0, help="chase altitude, m")
    p.add_argument("--no-gt", action="store_true", help="do not draw the ground-truth box")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import math

    import cv2
    from tqdm import tqdm

    from companion.wire import Visibility
    from flight_sim.scene.chase import ChaseCamera, ChaseSpec
    from flight_sim.scene.world import World

    scenario = scenario_from_args(args)
    duration = scenario.duration_s if args.duration is None else args.duration
    if not (math.isfinite(duration) and duration > 0 and math.isfinite(args.start)):
        print("flight-sim render: --duration must be > 0 and --start finite", file=sys.stderr)
        return 2
    world = World(scenario, args.seed)
    try:
        chase = ChaseCamera(world, ChaseSpec(behind_m=args.behind, altitude_m=args.altitude, seed=world.seed))
    except ValueError as exc:
        print(f"flight-sim render: {exc}", file=sys.stderr)
        return 2
    intr = world.intrinsics
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)  # like every other --out
    fourcc = cv2.VideoWriter_fourcc(*("MJPG" if args.out.lower().endswith(".avi") else "mp4v"))
    writer = cv2.VideoWriter(args.out, fourcc, world.fps, (intr.width_px, intr.height_px))
    if not writer.isOpened():
        print(f"flight-sim render: cannot open {args.out} for writing", file=sys.stderr)
        return 1
    n = max(1, round(duration * world.fps))
    colors = {Visibility.IN_VIEW: (0, 255, 0), Visibility.PARTIAL: (0, 200, 255)}
    counts = dict.fromkeys(Visibility, 0)
    try:
        for i in tqdm(range(n), unit="frame", desc=scenario.id):
            t = args.start + i / world.fps
            pose = chase.pose(t)
            img, gt = world.render(pose, t, i, chase.pose(t - scenario.camera.exposure_s))
            counts[gt.visibility] += 1
            if not args.no_gt and gt.visibility != Visibility.OUT_OF_VIEW:
                p0 = (round(gt.x_px), round(gt.y_px))
                p1 = (round(gt.x_px + gt.w_px), round(gt.y_px + gt.h_px))
                cv2.rectangle(img, p0, p1, colors[gt.visibility], 2, cv2.LINE_AA)
            label = f"{scenario.id} f{i} t={t:6.2f}s {gt.visibility.name} {gt.visible_fraction:.2f}"
            cv2.putText(img, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
            writer.write(img)
    finally:
        writer.release()
    summary = ", ".join(f"{v.name.lower()} {c}" for v, c in counts.items())
    print(f"wrote {n} frames ({summary}) to {args.out}")
    return 0
