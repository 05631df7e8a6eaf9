"""mission: fly follow-target missions end to end and write their reports."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from missions import __version__
from pvtpp.cliutil import add_subcommands, make_parser, run

#: modules that add sub-commands; each must import its heavy dependencies lazily
SUBCOMMAND_MODULES: list[str] = [
    "missions.runner",
    "missions.compare",
    "missions.sweep",
    "missions.validate",
    "missions.demo",
]


def build_parser() -> argparse.ArgumentParser:
    parser, sub = make_parser("mission", __doc__.splitlines()[0], __version__)
    add_subcommands(sub, SUBCOMMAND_MODULES)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
