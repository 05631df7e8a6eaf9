"""The arguments that name a scenario, shared by the scene's sub-commands (``render``, ``dataset``)."""

from __future__ import annotations

import argparse

__all__ = ["add_scenario_arguments", "scenario_from_args"]


def add_scenario_arguments(p: argparse.ArgumentParser, seed_help: str) -> None:
    """``--scenario ID`` (required), ``--set KEY=VALUE`` (repeatable) and ``--seed N``."""
    p.add_argument("--scenario", required=True, help="scenario id (see flight-sim list)")
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
        help="override a scenario field, e.g. target.path.speed_m_s=12 (repeatable)",
    )  # fmt: skip
    p.add_argument("--seed", type=int, default=None, help=seed_help)


def scenario_from_args(args: argparse.Namespace):
    """The ``--scenario`` with the ``--set`` overrides applied.

    An unknown id or a bad ``--set`` raises; the CLI runner reports it (exit 2, the known ids listed).
    """
    from flight_sim.scene.scenarios import get_scenario

    return get_scenario(args.scenario).with_overrides(args.overrides)
