"""``pvtpp tracker train|eval|export`` (the default tracker; offline AUC / DP; ONNX graphs) and ``pvtpp profile``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pvtpp.cliutil import add_config_arguments, add_list_option, flat, parse_list, resolved_config
from pvtpp.onnx_fp16 import add_export_options

DEFAULT_OUT = "pvtpp/trackers/weights/siamrpn_tiny.pt"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    add_profile_parser(subparsers)
    p = subparsers.add_parser("tracker", help="train / evaluate visual trackers")
    sub = p.add_subparsers(dest="tracker_command", metavar="ACTION")
    sub.required = True

    t = sub.add_parser(
        "train",
        help="train the default SiamRPN++-style tracker on synthetic aerial sequences",
    )
    add_config_arguments(
        t,
        "YAML TrackerTrainConfig (pvtpp.trackers.training.TrackerTrainConfig)",
        "TrackerTrainConfig",
        "steps=600",
    )
    t.add_argument("--out", type=Path, default=Path(DEFAULT_OUT), help="checkpoint path")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_train)

    e = sub.add_parser(
        "eval",
        help="offline OPE success AUC / precision DP on held-out synthetic sequences or a dataset",
        description="Offline one-pass evaluation. Without --dataset: held-out synthetic aerial "
        "sequences (--sequences, --frames, --seed-offset). With --dataset DIR: every sequence of a "
        "dataset with images (uav123, uav20l, dtb70 -- the simulator's `flight-sim dataset` export "
        "--, uavdt); the plain <video>.txt folder layout holds no images.",
    )
    e.add_argument(
        "trackers",
        nargs="+",
        help="tracker ids (pvtpp list trackers), space- or comma-separated, e.g. siamrpn-tiny opencv-mil",
    )
    e.add_argument("--checkpoint", type=Path, help="checkpoint for the (single) tracker")
    e.add_argument("--dataset", type=Path, help="score on this dataset root instead of synthetic sequences")
    e.add_argument("--format", help="layout of --dataset: uav123, uav20l, dtb70, uavdt (default: detected)")
    e.add_argument("--sequences", type=int, default=8, help="number of held-out sequences (seeds 0..N-1)")
    e.add_argument("--frames", type=int, default=150, help="frames per synthetic sequence")
    e.add_argument("--seed-offset", type=int, default=0, help="first sequence seed")
    e.add_argument(
        "--out",
        type=Path,
        help="write the results as JSON here, and the success / precision plot beside it (.png)",
    )
    e.add_argument("--threads", type=int, default=1, help="torch / OpenCV threads")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(func=_cmd_eval)

    x = sub.add_parser(
        "export",
        help="write a SiamRPN tracker's network as ONNX graphs (template; search + head) with a manifest",
        description="Writes template.onnx, search.onnx (search size dynamic) and manifest.json into "
        "--out; the tracker id siamrpn-tiny-onnx-v1 runs such a folder with ONNX Runtime "
        "(tracking.tracker_checkpoint: the folder).",
    )
    x.add_argument("tracker", nargs="?", default="siamrpn-tiny-v1", help="a SiamRPN tracker id")
    x.add_argument("--checkpoint", type=Path, help="its weights (default: the tracker's shipped weights)")
    x.add_argument("--format", choices=["onnx"], default="onnx", help="graph format")
    add_export_options(x)
    x.set_defaults(func=_cmd_export)


def add_profile_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "profile",
        help="measure a tracker (+ predictor) here and write a latency profile (YAML)",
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
    p.add_argument("--frames", type=int, default=60, help="frames to track")
    p.add_argument("--width", type=int, default=640, help="frame width (px)")
    p.add_argument("--height", type=int, default=480, help="frame height (px)")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: leave as is)")
    add_list_option(
        p,
        "--providers",
        parse_list,
        "ONNX Runtime execution providers of an ONNX tracker and predictor, in order "
        "(e.g. TensorrtExecutionProvider,CUDAExecutionProvider; a missing one is an error here)",
    )
    p.add_argument(
        "--device",
        choices=["cpu", "cuda", "auto"],
        default="cpu",
        help="where a torch tracker and predictor run (tracking.device)",
    )
    p.set_defaults(func=_cmd_profile)


def _profiled_parts(args: argparse.Namespace) -> tuple:
    """The tracker and predictor ``pvtpp profile`` measures, on ``--providers`` / ``--device``."""
    from pvtpp.devices import resolve_device
    from pvtpp.onnxrt import OnnxRuntimeConfig
    from pvtpp.registries import PREDICTORS, TRACKERS
    from pvtpp.trackers import load_tracker
    from pvtpp.trackers.profiling import build_predictor

    providers = flat(args.providers)
    device = resolve_device(args.device, "--device")
    parts = []
    for what, name, registry in (
        ("tracker", args.tracker, TRACKERS),
        ("predictor", args.predictor, PREDICTORS),
    ):
        if name is None:
            parts.append(None)
            continue
        kw = {}
        if providers:
            config_class = getattr(registry.load(name), "config_class", None)
            if not (isinstance(config_class, type) and issubclass(config_class, OnnxRuntimeConfig)):
                raise ValueError(f"--providers: {what} {name} is not an ONNX {what}")
            kw["config"] = config_class(providers=providers, skip_missing_providers=False)
        if what == "tracker":
            part = load_tracker(name, checkpoint=args.checkpoint, **kw)
        else:
            part = build_predictor(name, 30.0, **kw)
        if device != "cpu" and not part.runs_on_torch_device:
            if args.device == "cuda":
                raise ValueError(f"--device cuda: {what} {name} does not run on torch (ONNX: --providers)")
        elif device != "cpu":
            part.use_device(device)
        parts.append(part)
    return parts[0], parts[1]


def _cmd_profile(args: argparse.Namespace) -> int:
    from pvtpp.bench.latency import save_profile
    from pvtpp.clock import MonotonicClock
    from pvtpp.trackers.profiling import machine_name, measure, to_profile

    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    tracker, predictor = _profiled_parts(args)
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
    from pvtpp.trackers.training import TrackerTrainConfig, train

    cfg = resolved_config(TrackerTrainConfig, args)
    if cfg is None:  # --print-config
        return 0
    res = train(cfg, args.out, MonotonicClock(), progress=not args.no_progress)
    print(
        f"wrote {res.checkpoint}: {res.steps_done} steps, final loss {res.final_loss:.4f}, {res.elapsed_s:.0f} s"
    )
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from pvtpp.trackers.evaluate import check_tracker_ids, dataset_sequences, evaluate_trackers, plot_curves

    trackers = [t for arg in args.trackers for t in arg.split(",") if t]
    check_tracker_ids(trackers)  # an unknown id: one line and exit 2, before any work
    if args.checkpoint is not None and len(trackers) != 1:
        print("error: --checkpoint needs exactly one tracker id", file=sys.stderr)
        return 2
    sequences = dataset_sequences(args.dataset, args.format) if args.dataset is not None else None

    import cv2
    import torch

    from pvtpp.data.aerial import AerialConfig

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    seeds = list(range(args.seed_offset, args.seed_offset + args.sequences))
    results = evaluate_trackers(
        trackers,
        seeds,
        AerialConfig(n_frames=args.frames),
        checkpoint=args.checkpoint,
        progress=not args.no_progress,
        sequences=sequences,
    )
    where = (
        f"{args.dataset}: {len(sequences)} sequences"
        if sequences is not None
        else f"{len(seeds)} sequences x {args.frames} frames"
    )
    print(f"{'tracker':<22} {'AUC':>6} {'DP@20':>6} {'mean IoU':>8} {'score':>6} {'FPS':>6}  ({where})")
    for r in results:
        print(f"{r.tracker:<22} {r.auc:6.3f} {r.dp:6.3f} {r.mean_iou:8.3f} {r.mean_score:6.3f} {r.fps:6.1f}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps([r.to_json() for r in results], indent=2))
        plot = plot_curves(results, args.out.with_suffix(".png"))
        print(f"wrote {args.out} and {plot}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from pvtpp.trackers import load_tracker, shipped_weights
    from pvtpp.trackers.siamrpn import SiamRPNTracker

    shipped = shipped_weights(args.tracker)
    if args.checkpoint is None and shipped is None:
        print(f"error: {args.tracker} has no shipped weights: give --checkpoint", file=sys.stderr)
        return 2
    tracker = load_tracker(args.tracker, checkpoint=args.checkpoint)
    if not isinstance(tracker, SiamRPNTracker) or tracker.model is None:
        print(f"error: {args.tracker} is not a torch SiamRPN tracker; only those export", file=sys.stderr)
        return 2
    from pvtpp.trackers.onnx_runtime import export_siamrpn

    checkpoint = args.checkpoint if args.checkpoint is not None else shipped
    manifest = export_siamrpn(tracker.model, args.out, args.tracker, checkpoint, fp16=args.fp16)
    print(f"wrote {args.out}: template.onnx, search.onnx, {manifest.name}")
    return 0
