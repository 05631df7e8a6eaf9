"""pvtpp: the e-LAE benchmark, predictor training and model tools."""

from __future__ import annotations

import argparse
import sys

from pvtpp import __version__
from pvtpp.cliutil import Tool
from pvtpp.registries import ALL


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


#: the modules that add sub-commands; each imports its heavy dependencies lazily
SUBCOMMANDS = ("pvtpp.bench.cli", "pvtpp.trackers.cli", "pvtpp.predictors.cli", "pvtpp.train.cli")
TOOL = Tool("pvtpp", __doc__, __version__, SUBCOMMANDS, extra=_add_list)
build_parser = TOOL.build_parser
main = TOOL.main

if __name__ == "__main__":
    sys.exit(main())
