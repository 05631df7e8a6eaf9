"""flight-sim: JSBSim multirotor, simulated autopilot, gimbal camera and ground truth over MAVLink and zenoh."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from flight_sim import __version__
from pvtpp.cliutil import make_tool_parser, run

#: modules that add sub-commands; each must import its heavy dependencies lazily
SUBCOMMAND_MODULES: list[str] = [
    "flight_sim.serve",
    "flight_sim.scene.cli_list",
    "flight_sim.scene.cli_render",
    "flight_sim.scene.cli_dataset",
]


def build_parser() -> argparse.ArgumentParser:
    return make_tool_parser("flight-sim", __doc__, __version__, SUBCOMMAND_MODULES)


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
