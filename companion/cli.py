"""companion: the onboard tracking process (frames -> tracker -> PVT++ -> MAVLink setpoints)."""

from __future__ import annotations

from companion import __version__
from pvtpp.cliutil import Tool, exit_process

#: the modules that add sub-commands; each imports its heavy dependencies lazily
SUBCOMMANDS = ("companion.run_cmd", "companion.cle_cmd", "companion.doctor")
TOOL = Tool("companion", __doc__, __version__, SUBCOMMANDS)
build_parser = TOOL.build_parser
main = TOOL.main

if __name__ == "__main__":
    exit_process(main())
