"""``python -m missions.sim_entry --scenario-override FILE [--module M] serve ...``: the simulator with
a mission's target override.

``flight-sim serve`` takes a scenario id; a mission may change the scenario's target path. This
entry point applies the override (``Scenario.override``, which rejects unknown keys), registers the
result in the scenario registry under ``<id>+mission`` in this process, and runs the simulator's own
CLI with that id. Nothing of the simulator is copied or patched.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Sequence

#: the overridden scenario, looked up through the registry entry registered in main()
OVERRIDDEN = None


def main(argv: Sequence[str] | None = None) -> int:
    global OVERRIDDEN
    p = argparse.ArgumentParser(prog="missions.sim_entry", add_help=False, allow_abbrev=False)
    p.add_argument("--scenario-override", required=True, help="JSON file with the scenario changes")
    p.add_argument("--module", default="flight_sim.cli", help="the simulator CLI module")
    args, rest = p.parse_known_args(argv)
    from flight_sim.scene.scenarios import SCENARIOS, get_scenario

    rest = list(rest)
    try:
        i = rest.index("--scenario")
    except ValueError:
        print("missions.sim_entry: --scenario ID is required", file=sys.stderr)
        return 2
    base_id = rest[i + 1]
    with open(args.scenario_override) as f:
        changes = json.load(f)
    OVERRIDDEN = get_scenario(base_id).override(changes, source=args.scenario_override)
    new_id = f"{SCENARIOS.resolve(base_id).id}+mission"
    SCENARIOS.register(new_id, f"{__name__}:OVERRIDDEN", f"{base_id} with a mission's overrides")
    rest[i + 1] = new_id
    cli = importlib.import_module(args.module)
    return int(cli.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
