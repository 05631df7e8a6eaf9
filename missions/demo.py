"""`mission demo --out DIR`: the README's main command.

Flies the library's follow-car mission in lockstep with the emulated Jetson Xavier SiamRPN++ Mobile
latency profile twice, once without latency compensation (``none``) and once with PVT++'s motion
predictor (``pvtpp-m``), and writes the comparison (``DIR/comparison.md``, ``.csv``, ``.png``)
plus each run's summary, flight log and plots. Unless ``--no-zero-latency`` it also flies the
zero-latency reference (``DIR/none@0ms/``) and shows the latency recovery (``DIR/recovery.md``,
the fourth panel of ``comparison.png``). The flights run ``--jobs`` at a time (default: all three
at once: two at a time the third flew alone; on 2 cores 41.0 s against 43.7 s, medians of three
alternated runs), with the same results as one after the other.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from importlib import resources
from pathlib import Path

log = logging.getLogger(__name__)

#: companion overrides the demo flies with (none: the companion's shipped defaults)
DEMO_COMPANION_SET: tuple[str, ...] = ()
#: the predictors the demo compares
DEMO_PREDICTORS = ("none", "pvtpp-m")
FALLBACK_TRACKER = "opencv-mil-v1"


def library_spec_path(name: str) -> Path:
    """A file of the mission library (``missions/library/<name>.yaml``)."""
    p = Path(str(resources.files("missions") / "library" / f"{name}.yaml"))
    if not p.is_file():
        known = sorted(q.stem for q in p.parent.glob("*.yaml"))
        raise FileNotFoundError(f"no library mission {name!r} (known: {', '.join(known)})")
    return p


def _weights_readable(path: Path) -> str | None:
    """None if ``path`` is a torch checkpoint whose archive header reads (a zip holding a
    ``data.pkl``, what ``torch.save`` writes); otherwise why not. Reads the zip's directory only."""
    import zipfile

    if not path.is_file():
        return f"FileNotFoundError: {path} does not exist"
    try:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
    except (OSError, zipfile.BadZipFile) as exc:
        return f"{type(exc).__name__}: {path}: {exc}"
    if not any(n == "data.pkl" or n.endswith("/data.pkl") for n in names):
        return f"ValueError: {path} is not a torch checkpoint (no data.pkl)"
    return None


def _tracker_usable(name: str) -> str | None:
    """None if the tracker builds here; otherwise why not (e.g. its weights are not shipped).

    A tracker with a shipped weights file is checked without building it (no torch import in this
    process, which flies nothing itself): torch is installed and the weights file's header reads.
    Any other tracker is built once."""
    import importlib.util

    from pvtpp.trackers import shipped_weights

    try:
        weights = shipped_weights(name)
    except Exception as exc:  # an id the registry cannot resolve: not usable
        return f"{type(exc).__name__}: {exc}"
    if weights is None or weights.is_dir():  # none, or an export that runs without torch: build it
        import pvtpp

        try:
            pvtpp.load_tracker(name)
        except Exception as exc:  # any failure to build means: not usable for the demo
            return f"{type(exc).__name__}: {exc}"
        return None
    if importlib.util.find_spec("torch") is None:
        return "ModuleNotFoundError: torch is not installed"
    return _weights_readable(weights)


def _cmd(args: argparse.Namespace) -> int:
    from missions.compare import FlyRun, compare, grid, print_grid_config, print_report_paths
    from missions.launch import RunnerOptions, RunnerPorts
    from missions.recovery import read_recovery
    from missions.spec import load_spec, validate_spec
    from pvtpp.cliutil import flat
    from pvtpp.config import ConfigError

    path = library_spec_path(args.mission)
    overrides = [f"duration_s={args.duration}", *args.set]
    try:
        spec = validate_spec(load_spec(path, overrides), str(path))
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    why = _tracker_usable(spec.tracker.name)
    if why is not None:  # e.g. a checkout without the trained weights
        print(
            f"warning: tracker {spec.tracker.name!r} cannot be built here ({why}); "
            f"the demo flies with {FALLBACK_TRACKER!r} instead",
            file=sys.stderr,
        )
        spec = dataclasses.replace(spec, tracker=dataclasses.replace(spec.tracker, name=FALLBACK_TRACKER))
    zero = not args.no_zero_latency
    predictors = flat(args.predictor, DEMO_PREDICTORS)
    if args.print_config:
        print_grid_config(spec, grid(spec, predictors, ()), zero)
        return 0
    if args.out is None:
        raise ValueError("--out is required (unless --print-config)")
    opts = RunnerOptions(
        ports=RunnerPorts(args.vehicle_port, args.gcs_port, args.camera_port, args.zenoh),
        extra_companion_args=tuple(
            a for kv in (*DEMO_COMPANION_SET, *args.companion_set) for a in ("--set", kv)
        ),
        land_timeout_sim_s=args.land_wait_s,
        wait_landed=args.land_wait_s > 0,
        background_plots=True,  # a worker flies its next run while its last run's plots are drawn
    )
    jobs = args.jobs if args.jobs is not None else len(predictors) + zero
    rows = compare(spec, predictors, args.out, run_fn=FlyRun(opts), jobs=jobs, zero_latency=zero)
    print(Path(args.out, "comparison.md").read_text())
    if zero:
        print(Path(args.out, "recovery.md").read_text())
    by = {r["predictor"]: r for r in rows}
    if "none" in by and "pvtpp-m" in by and by["none"]["cle_mean_px"] and by["pvtpp-m"]["cle_mean_px"]:
        a, b = by["none"]["cle_mean_px"], by["pvtpp-m"]["cle_mean_px"]
        word = "lower" if b < a else "higher"
        print(f"mean CLE: none {a:.2f} px, pvtpp-m {b:.2f} px ({abs(100 * (a - b) / a):.1f} % {word})")
    if zero:
        rec = {r["predictor"]: r["recovery"] for r in read_recovery(Path(args.out))}
        if rec.get("pvtpp-m") is not None:
            print(f"latency recovery of pvtpp-m: {100 * rec['pvtpp-m']:.1f} % (recovery.md)")
    print_report_paths(Path(args.out), zero)
    return 1 if any(r["failure"] for r in rows) else 0


def add_parser(subparsers) -> None:
    from missions.compare import add_flight_arguments, parse_list
    from pvtpp.cliutil import add_list_option

    p = subparsers.add_parser(
        "demo", help="fly follow-car (Xavier SiamRPN++ Mobile latency) with none vs pvtpp-m and compare"
    )
    p.add_argument("--out", default=None, help="output directory (required unless --print-config)")
    p.add_argument("--mission", default="follow-car", help="library mission")
    p.add_argument("--duration", type=float, default=15.0, help="follow time in simulated seconds")
    add_list_option(
        p, "--predictor", parse_list, "predictor ids", deprecated=["--predictors"], default=DEMO_PREDICTORS
    )
    p.add_argument("--land-wait-s", type=float, default=3.0, help="simulated seconds to wait for touchdown")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a spec field")
    p.add_argument("--companion-set", action="append", default=[], metavar="A.B=C", help="companion override")
    add_flight_arguments(p, all_at_once=True)
    g = p.add_argument_group("ports")
    g.add_argument("--vehicle-port", type=int, default=14540, help="sim <-> companion MAVLink UDP port")
    g.add_argument("--gcs-port", type=int, default=14550, help="sim -> GCS MAVLink UDP port")
    g.add_argument("--camera-port", type=int, default=14551, help="companion camera -> GCS MAVLink UDP port")
    g.add_argument("--zenoh", default="tcp/127.0.0.1:7447", help="zenoh endpoint the sim listens on")
    p.set_defaults(func=_cmd)
