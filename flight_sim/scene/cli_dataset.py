"""``flight-sim dataset``: render sequences in the DTB70 or UAV123 layout (see flight_sim.scene.dataset)."""

from __future__ import annotations

import argparse
import sys

from flight_sim.scene.cli_scenario import add_scenario_arguments, scenario_from_args

#: flight_sim.scene.dataset.LAYOUTS and dataset_routes.ROUTE_MODES, spelled here so the parser does
#: not import the renderer
LAYOUTS = ("dtb70", "uav123")
ROUTES = ("scenario", "random-turns")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "dataset", help="render sequences in the DTB70 or UAV123 layout with attributes"
    )
    add_scenario_arguments(p, seed_help="export seed (default: the scenario's)")
    p.add_argument("--sequences", type=int, required=True, help="number of sequences")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--frames", type=int, default=None, help="frames per sequence (default: the scenario's)")
    p.add_argument(
        "--layout",
        choices=LAYOUTS,
        default=LAYOUTS[0],
        help=f"folder layout: {' or '.join(LAYOUTS)} (pvtpp --format reads either; default: {LAYOUTS[0]})",
    )
    p.add_argument(
        "--routes",
        choices=ROUTES,
        default=ROUTES[0],
        help="the scenario's own route, or a random manoeuvre per sequence (turns, U-turns, S-bends, loops, "
        "braking; look-alikes, trees; the missions' chase geometry)",
    )
    p.add_argument(
        "--targets",
        default="car",
        help="with --routes random-turns: target kinds, comma-separated, cycled over the sequences (car,person)",
    )
    p.add_argument("--jpeg-quality", type=int, default=95, help="quality of the written JPEG frames (1..100)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from flight_sim.scene.dataset import ATTRIBUTES, export_dataset

    scenario = scenario_from_args(args)
    try:
        infos = export_dataset(
            scenario,
            args.sequences,
            args.out,
            args.seed,
            args.frames,
            args.jpeg_quality,
            layout=args.layout,
            routes=args.routes,
            targets=tuple(k.strip() for k in args.targets.split(",") if k.strip()),
        )
    except ValueError as exc:
        print(f"flight-sim dataset: {exc}", file=sys.stderr)
        return 2
    for info in infos:
        flags = " ".join(a for a in ATTRIBUTES if info.attributes[a]) or "-"
        print(f"{info.name}\t{info.n_frames} frames\t{flags}")
    print(f"wrote {len(infos)} sequences to {args.out} ({args.layout} layout)")
    return 0
