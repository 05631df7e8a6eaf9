"""``pvtpp predictor export``: a learned predictor's network as an ONNX graph with a manifest."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pvtpp.onnx_fp16 import add_export_options


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("predictor", help="learned predictor tools (ONNX export)")
    sub = p.add_subparsers(dest="predictor_command", required=True, metavar="COMMAND")
    x = sub.add_parser(
        "export",
        help="write a learned predictor's network (P_M, P_V, P_MV) as an ONNX graph with a manifest",
        description="Writes predictor.onnx and manifest.json into --out; the predictor ids "
        "pvtpp-m-onnx, pvtpp-v-onnx and pvtpp-mv-onnx run such a folder with ONNX Runtime "
        "(tracking.predictor_checkpoint: the folder).",
    )
    x.add_argument(
        "predictor", nargs="?", default="pvtpp-m", help="a learned predictor id or checkpoint file"
    )
    x.add_argument("--checkpoint", type=Path, help="its weights (default: the predictor's shipped weights)")
    x.add_argument(
        "--template-size",
        type=int,
        nargs=3,
        default=(256, 7, 7),
        metavar=("C", "H", "W"),
        help="the tracker's template feature (fixed in the graph; P_V / P_MV only)",
    )
    add_export_options(x)
    x.set_defaults(func=_cmd_export)


def _cmd_export(args: argparse.Namespace) -> int:
    import pvtpp
    from pvtpp.predictors.learned import LearnedPredictor
    from pvtpp.predictors.onnx_runtime import export_predictor

    if args.checkpoint is not None:
        predictor = pvtpp.load_predictor(args.predictor, checkpoint=args.checkpoint)
    else:
        predictor = pvtpp.load_predictor(args.predictor)
    if not isinstance(predictor, LearnedPredictor) or predictor.checkpoint_path is None:
        print(
            f"error: {args.predictor} is not a learned predictor with weights; only those export",
            file=sys.stderr,
        )
        return 2
    name = Path(args.predictor).stem if Path(args.predictor).suffix else args.predictor
    manifest = export_predictor(
        predictor, args.out, name, template_chw=tuple(args.template_size), fp16=args.fp16
    )
    print(f"wrote {args.out}: predictor.onnx, {manifest.name}")
    return 0
