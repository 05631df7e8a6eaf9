"""``pvtpp bench``: run trackers online (``run``), score raw results (``eval``), export the pairing in
the official layout (``pair``), and the e-LAE demo (``demo``)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from pvtpp.cliutil import DeprecatedAlias

log = logging.getLogger(__name__)


#: every ``pvtpp bench`` sub-command shows its defaults in ``--help``


def _add_pairing_inputs(p: argparse.ArgumentParser, gt_help: str) -> None:
    """``--gt``, ``--raw``, ``--fps`` and ``--sigmas``: what ``bench eval`` and ``bench pair`` pair."""
    p.add_argument("--gt", required=True, help=gt_help)
    p.add_argument("--raw", required=True, help="folder with one sub-folder per tracker")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate of the raw results")
    p.add_argument("--sigmas", default="0:1:0.02", help="start:stop:step (stop included) or a comma list")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("bench", help="e-LAE benchmark: run, eval, pair, demo")
    sub = p.add_subparsers(dest="bench_command", metavar="BENCH_COMMAND")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    e = sub.add_parser(
        "eval",
        help="score raw results (<raw>/<tracker>/<video>.pkl|.jsonl) with e-LAE",
    )
    _add_pairing_inputs(
        e, "dataset root (format detected) or a folder of <video>.txt (bench run writes one: OUT/<name>/gt)"
    )
    e.add_argument(
        "--out",
        required=True,
        metavar="FILE.json",
        help="report JSON file; the CSV table (FILE.csv) and the e-LAE figure (FILE.png) go beside it",
    )
    e.add_argument(
        "--plot", action=DeprecatedAlias, new="--out (the figure goes beside it)", help=argparse.SUPPRESS
    )
    e.add_argument(
        "--csv", action=DeprecatedAlias, new="--out (the table goes beside it)", help=argparse.SUPPRESS
    )
    e.add_argument(
        "--format", help="dataset format: uav123, uav20l, dtb70, uavdt, folder (default: detected)"
    )
    e.add_argument(
        "--strict-precision",
        action="store_true",
        help="count frames with an invalid ground-truth centre as precision misses (the toolkit counts them as hits)",
    )
    e.set_defaults(func=_cmd_eval)

    x = sub.add_parser(
        "pair",
        help="write the σ pairing in the official layout <out>/<tracker>/<σ>/<video>.txt",
    )
    _add_pairing_inputs(x, "dataset root or a folder of <video>.txt")
    x.add_argument("--out", required=True, help="output folder")
    x.add_argument("--format", help="dataset format (default: detected)")
    x.set_defaults(func=_cmd_pair)

    r = sub.add_parser(
        "run",
        help="run a tracker (+ predictor) online over a dataset, write raw results and the ground truth",
        description="Run a tracker (+ predictor) online over a dataset. Writes OUT/<name>/<video>.<fmt> "
        "and the ground truth it ran on, OUT/<name>/gt/<video>.txt; score with "
        "`pvtpp bench eval --gt OUT/<name>/gt --raw OUT --out report.json`. The plain folder layout "
        "(<video>.txt) holds no images: only the oracle tracker gt-noise runs on it.",
    )
    r.add_argument("--dataset", required=True, help="a dataset root, or 'synthetic'")
    r.add_argument("--format", help="dataset format (default: detected)")
    r.add_argument("--synthetic-sequences", type=int, default=8, help="sequences of --dataset synthetic")
    r.add_argument("--synthetic-frames", type=int, default=300, help="frames per synthetic sequence")
    r.add_argument("--sequences", help="comma list of video names (default: all)")
    r.add_argument("--tracker", default="gt-noise", help="tracker registry id (pvtpp list trackers)")
    r.add_argument("--tracker-config", help="YAML config for the tracker")
    r.add_argument("--tracker-checkpoint", help="weights for the tracker (passed as checkpoint=)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="tracker config override")
    r.add_argument(
        "--predictor",
        default="none",
        help="predictor registry id (pvtpp list predictors), a predictor checkpoint file, or none",
    )
    r.add_argument(
        "--predictor-checkpoint",
        help="weights for the predictor (a `pvtpp train` or official PVT++ checkpoint), loaded as the "
        "companion's tracking.predictor_checkpoint",
    )
    r.add_argument(
        "--latency",
        default="measured",
        help="'measured' (wall clock), a latency profile id, a profile YAML, a fixed latency such as 45ms (also fixed:45), or trace:<raw .pkl/.jsonl>",
    )
    r.add_argument("--fps", type=float, default=30.0, help="frame rate of the stream")
    r.add_argument("--seed", type=int, default=0, help="seed of the synthetic data and the latency samples")
    r.add_argument("--name", help="result folder name (default: tracker+predictor@latency)")
    r.add_argument("--raw-format", choices=("jsonl", "pkl"), default="jsonl", help="raw-result file format")
    r.add_argument(
        "--out", required=True, help="raw-results root; files go to OUT/<name>/<video>.<fmt>, OUT/<name>/gt/"
    )
    r.set_defaults(func=_cmd_run)

    d = sub.add_parser(
        "demo",
        help="synthetic dataset + gt-noise tracker + latency profiles -> report and plot",
    )
    d.add_argument("--out", required=True, help="output folder")
    d.add_argument("--sequences", type=int, default=8, help="synthetic sequences")
    d.add_argument("--frames", type=int, default=300, help="frames per sequence")
    d.add_argument(
        "--seed", type=int, default=0, help="seed of the data, the tracker noise and the latencies"
    )
    d.set_defaults(func=_cmd_demo)


def _errors() -> tuple[type[BaseException], ...]:
    from pvtpp.bench.evaluate import EvalError
    from pvtpp.config import ConfigError
    from pvtpp.data.base import DatasetError
    from pvtpp.records.raw import RawFormatError
    from pvtpp.registry import UnknownEntryError

    return (EvalError, RawFormatError, DatasetError, ConfigError, UnknownEntryError, ValueError, OSError)


def _fail(exc: BaseException) -> int:
    print(f"error: {exc}", file=sys.stderr)
    return 2


def _scoring_inputs(args: argparse.Namespace):
    """The inputs of ``bench eval`` / ``bench pair`` (options of :func:`_add_pairing_inputs` and ``--format``)."""
    from pvtpp.bench.workflow import ScoringInputs

    return ScoringInputs(args.gt, args.raw, args.fps, args.sigmas, args.format)


def _cmd_eval(args: argparse.Namespace) -> int:
    try:
        from pvtpp.bench.workflow import evaluate_dirs

        report = evaluate_dirs(
            _scoring_inputs(args),
            args.out,
            plot=args.plot or Path(args.out).with_suffix(".png"),
            csv_path=args.csv,
            strict_precision=args.strict_precision,
        )
    except _errors() as exc:
        return _fail(exc)
    from pvtpp.bench.report import format_table

    print(format_table(report))
    out = Path(args.out)
    print(f"wrote {out}, {args.csv or out.with_suffix('.csv')} and {args.plot or out.with_suffix('.png')}")
    return 0


def _cmd_pair(args: argparse.Namespace) -> int:
    try:
        from pvtpp.bench.workflow import export_official_pairs

        n = export_official_pairs(_scoring_inputs(args), args.out)
    except _errors() as exc:
        return _fail(exc)
    print(f"wrote {n} paired result files under {args.out}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    try:
        from pvtpp.bench.workflow import run_to_dir

        out = run_to_dir(
            dataset=args.dataset,
            dataset_format=args.format,
            tracker=args.tracker,
            tracker_config=args.tracker_config,
            overrides=args.set,
            tracker_checkpoint=args.tracker_checkpoint,
            predictor=args.predictor,
            predictor_checkpoint=args.predictor_checkpoint,
            latency=args.latency,
            fps=args.fps,
            seed=args.seed,
            out_root=args.out,
            name=args.name,
            raw_format=args.raw_format,
            sequences=args.sequences.split(",") if args.sequences else None,
            synthetic_sequences=args.synthetic_sequences,
            synthetic_frames=args.synthetic_frames,
        )
    except _errors() as exc:
        return _fail(exc)
    from pvtpp.bench.workflow import GT_FOLDER

    print(f"wrote raw results to {out}")
    print(f"wrote the ground truth they ran on to {out / GT_FOLDER}")
    print(
        f"score with: pvtpp bench eval --gt {out / GT_FOLDER} --raw {out.parent} --out {out.parent / 'elae.json'}"
    )
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    try:
        from pvtpp.bench.workflow import demo

        report = demo(Path(args.out), n_sequences=args.sequences, n_frames=args.frames, seed=args.seed)
    except _errors() as exc:
        return _fail(exc)
    from pvtpp.bench.report import format_table

    print(format_table(report))
    print(f"wrote {args.out}/elae.json, elae.csv and elae.png")
    return 0
