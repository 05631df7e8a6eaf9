"""``pvtpp train``: train a PVT++ predictor (or the learnable KF) from a YAML config."""

from __future__ import annotations

import argparse

from pvtpp.cliutil import add_config_arguments, resolved_config


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "train",
        help="train a predictor (P_M, P_V, P_MV or the learnable KF)",
        description="Train a predictor from a YAML config (see docs/predictors.md). The checkpoint "
        "(with its config) is rewritten atomically after every epoch; --resume continues it. "
        "--print-config shows every key with its resolved value.",
    )
    add_config_arguments(
        p, "YAML training config (default: the official P_M settings)", "TrainConfig", "optim.epoch=5"
    )
    p.add_argument("--out", help="checkpoint path to write (.pt); required unless --print-config")
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:0 ...")
    p.add_argument("--resume", action="store_true", help="continue the checkpoint at --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from pvtpp.train.config import TrainConfig

    cfg = resolved_config(TrainConfig, args)
    if cfg is None:  # --print-config
        return 0
    if not args.out:
        raise ValueError("--out is required (the checkpoint to write)")  # one line and exit 2
    from pvtpp.train.run import train

    path = train(cfg, args.out, device=args.device, resume=args.resume, progress=not args.no_progress)
    print(f"wrote {path}")
    return 0
