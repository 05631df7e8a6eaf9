"""``flight-sim list``: every registered scenario id, one per line, then its description."""

from __future__ import annotations

import argparse


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("list", help="list the registered scenarios (id, then description)")
    p.add_argument("--long", action="store_true", help="also print each scenario's target, path and extras")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from flight_sim.scene.scenarios import SCENARIOS, get_scenario

    for entry in SCENARIOS.entries():
        print(f"{entry.id}\t{entry.description}")
        if args.long:
            sc = get_scenario(entry.id)
            print(
                f"  target={sc.target.kind} path={sc.target.path.type} speed={sc.target.path.speed_m_s} m/s "
                f"duration={sc.duration_s} s distractors={len(sc.distractors)} occluders={len(sc.occluders)} "
                f"seed={sc.seed}"
            )
    return 0
