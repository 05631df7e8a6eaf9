"""pvtpp: the e-LAE benchmark, predictor training and model tools."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from pvtpp import __version__
from pvtpp.cliutil import make_tool_parser, run
from pvtpp.registries import ALL

#: modules that add sub-commands; each must import its heavy dependencies lazily
SUBCOMMAND_MODULES: list[str] = [
    "pvtpp.bench.cli",
    "pvtpp.trackers.cli",
    "pvtpp.train.cli",
]


def _cmd_list(args: argparse.Namespace) -> int:
    for kind in [args.registry] if args.registry else sorted(ALL):
        print(f"# {kind}")
        for entry in ALL[kind].entries():
            print(f"{entry.id}\t{entry.description}")
    return 0


def _add_list(sub) -> None:
    p = sub.add_parser("list", help="list registered trackers, predictors, datasets and latency profiles")
    p.add_argument("registry", nargs="?", choices=sorted(ALL), help="only this registry")
    p.set_defaults(func=_cmd_list)


def build_parser() -> argparse.ArgumentParser:
    return make_tool_parser("pvtpp", __doc__, __version__, SUBCOMMAND_MODULES, extra=_add_list)


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
