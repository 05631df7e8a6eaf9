"""companion: the onboard tracking process (frames -> tracker -> PVT++ -> MAVLink setpoints)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from companion import __version__
from pvtpp.cliutil import make_tool_parser, run

#: modules that add sub-commands; each must import its heavy dependencies lazily
SUBCOMMAND_MODULES: list[str] = ["companion.run_cmd", "companion.cle_cmd"]


def build_parser() -> argparse.ArgumentParser:
    return make_tool_parser("companion", __doc__, __version__, SUBCOMMAND_MODULES)


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
