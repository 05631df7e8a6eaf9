"""``pvtpp tracker train|eval`` (the default tracker; offline AUC / DP) and ``pvtpp profile``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

DEFAULT_OUT = "pvtpp/trackers/weights/siamrpn_tiny.pt"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    add_profile_parser(subparsers)
    p = subparsers.add_parser("tracker", help="train / evaluate visual trackers")
    sub = p.add_subparsers(dest="tracker_command", metavar="ACTION")
    sub.required = True

    t = sub.add_parser(
        "train", help="train the default SiamRPN++-style tracker on synthetic aerial sequences"
    )
    t.add_argument(
        "--config", type=Path, help="YAML TrackerTrainConfig (pvtpp.trackers.training.TrackerTrainConfig)"
    )
    t.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key, e.g. --set steps=600 (repeatable)",
    )
    t.add_argument(
        "--out", type=Path, default=Path(DEFAULT_OUT), help=f"checkpoint path (default {DEFAULT_OUT})"
    )
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_train)

    e = sub.add_parser("eval", help="offline OPE success AUC / precision DP on held-out synthetic sequences")
    e.add_argument(
        "trackers", nargs="+", help="tracker ids (pvtpp list trackers), e.g. siamrpn-tiny opencv-mil"
    )
    e.add_argument("--checkpoint", type=Path, help="checkpoint for the (single) tracker")
    e.add_argument("--sequences", type=int, default=8, help="number of held-out sequences (seeds 0..N-1)")
    e.add_argument("--frames", type=int, default=150, help="frames per sequence")
    e.add_argument("--seed-offset", type=int, default=0, help="first sequence seed")
    e.add_argument("--json", type=Path, help="write the results here as JSON")
    e.add_argument("--plot", type=Path, help="write success / precision plots (PNG) here")
    e.add_argument("--threads", type=int, default=1, help="torch / OpenCV threads (default 1)")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(func=_cmd_eval)


def add_profile_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "profile", help="measure a tracker (+ predictor) here and write a latency profile (YAML)"
    )
    p.add_argument("tracker", help="tracker id, e.g. siamrpn-tiny")
    p.add_argument("--checkpoint", type=Path, help="weights for the tracker")
    p.add_argument("--predictor", help="predictor id (pvtpp list predictors) to time per frame as well")
    p.add_argument("--out", type=Path, required=True, help="profile file to write (.yaml)")
    p.add_argument("--id", help="profile id (default <platform>-<tracker>)")
    p.add_argument("--platform", help="platform name (default: this machine's OS-arch-cpus)")
    p.add_argument(
        "--kind",
        choices=["trace", "normal"],
        default="trace",
        help="replay the measured calls (trace) or fit a clipped normal (normal)",
    )
    p.add_argument("--frames", type=int, default=60, help="frames to track (default 60)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: leave as is)")
    p.set_defaults(func=_cmd_profile)


def _cmd_profile(args: argparse.Namespace) -> int:
    from pvtpp.bench.latency import save_profile
    from pvtpp.clock import MonotonicClock
    from pvtpp.trackers import load_tracker
    from pvtpp.trackers.profiling import build_predictor, machine_name, measure, to_profile

    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    tracker = load_tracker(args.tracker, checkpoint=args.checkpoint)
    predictor = build_predictor(args.predictor, 30.0) if args.predictor else None
    m = measure(tracker, MonotonicClock(), args.frames, args.width, args.height, predictor=predictor)
    plat = args.platform or machine_name()
    model = args.tracker + (f"+{args.predictor}" if args.predictor else "")
    pid = args.id or f"{plat}-{model}".lower().replace("_", "-").replace("+", "-")
    prof = to_profile(m, pid, model, plat, args.kind)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_profile(prof, args.out)
    print(f"wrote {args.out}: {prof.description}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from pvtpp.clock import MonotonicClock
    from pvtpp.config import load_config
    from pvtpp.trackers.training import TrackerTrainConfig, train

    cfg = load_config(TrackerTrainConfig, args.config, args.overrides)
    res = train(cfg, args.out, MonotonicClock(), progress=not args.no_progress)
    print(
        f"wrote {res.checkpoint}: {res.steps_done} steps, final loss {res.final_loss:.4f}, {res.elapsed_s:.0f} s"
    )
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    import cv2
    import torch

    from pvtpp.data.aerial import AerialConfig
    from pvtpp.trackers.evaluate import evaluate_trackers, plot_curves

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    if args.checkpoint is not None and len(args.trackers) != 1:
        print("--checkpoint needs exactly one tracker id")
        return 2
    seeds = list(range(args.seed_offset, args.seed_offset + args.sequences))
    results = evaluate_trackers(
        args.trackers,
        seeds,
        AerialConfig(n_frames=args.frames),
        checkpoint=args.checkpoint,
        progress=not args.no_progress,
    )
    print(
        f"{'tracker':<22} {'AUC':>6} {'DP@20':>6} {'mean IoU':>8} {'FPS':>6}  ({len(seeds)} sequences x {args.frames} frames)"
    )
    for r in results:
        print(f"{r.tracker:<22} {r.auc:6.3f} {r.dp:6.3f} {r.mean_iou:8.3f} {r.fps:6.1f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([r.to_json() for r in results], indent=2))
    if args.plot:
        plot_curves(results, args.plot)
    return 0
