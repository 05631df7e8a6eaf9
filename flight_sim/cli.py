"""flight-sim: JSBSim multirotor, simulated autopilot, gimbal camera and ground truth over MAVLink and zenoh."""

from __future__ import annotations

from flight_sim import __version__
from pvtpp.cliutil import Tool, exit_process

#: the modules that add sub-commands; each imports its heavy dependencies lazily
SUBCOMMANDS = (
    "flight_sim.serve",
    "flight_sim.scene.cli_list",
    "flight_sim.scene.cli_render",
    "flight_sim.scene.cli_dataset",
)
TOOL = Tool("flight-sim", __doc__, __version__, SUBCOMMANDS)
build_parser = TOOL.build_parser
main = TOOL.main

if __name__ == "__main__":
    exit_process(main())
