"""`mission validate SPEC...`: load and check mission files without flying them.

Exit status 0 when every file is valid, 2 when one is not (a bad input, as every other command)."""

from __future__ import annotations

import argparse
import sys


def _cmd(args: argparse.Namespace) -> int:
    from missions.spec import load_spec, validate_spec
    from pvtpp.config import ConfigError

    bad = 0
    for path in args.specs:
        try:
            spec = validate_spec(load_spec(path, args.set), path)
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            bad += 1
            continue
        lat = spec.latency_spec.label
        print(
            f"ok: {path}: {spec.name} ({spec.scenario}, {spec.duration_s:g} s, {spec.clock}, "
            f"tracker {spec.tracker.name}, predictor {spec.predictor.name}, latency {lat})"
        )
    return 2 if bad else 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "validate",
        help="check mission files (types, ids, overrides) without flying; exit 2 if one is bad",
    )
    p.add_argument("specs", nargs="+", help="mission YAML files")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a spec field")
    p.set_defaults(func=_cmd)
