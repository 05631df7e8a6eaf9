"""mission: fly follow-target missions end to end and write their reports."""

from __future__ import annotations

import sys

from missions import __version__
from pvtpp.cliutil import Tool

#: the modules that add sub-commands; each imports its heavy dependencies lazily
SUBCOMMANDS = ("missions.runner", "missions.compare", "missions.sweep", "missions.validate", "missions.demo")
TOOL = Tool("mission", __doc__, __version__, SUBCOMMANDS)
build_parser = TOOL.build_parser
main = TOOL.main

if __name__ == "__main__":
    sys.exit(main())
