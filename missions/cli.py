"""mission: fly follow-target missions end to end and write their reports."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from missions import __version__
from pvtpp.cliutil import make_tool_parser, run

#: modules that add sub-commands; each must import its heavy dependencies lazily
SUBCOMMAND_MODULES: list[str] = [
    "missions.runner",
    "missions.compare",
    "missions.sweep",
    "missions.validate",
    "missions.demo",
]


def build_parser() -> argparse.ArgumentParser:
    return make_tool_parser("mission", __doc__, __version__, SUBCOMMAND_MODULES)


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
