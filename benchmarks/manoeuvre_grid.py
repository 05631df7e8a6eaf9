"""The manoeuvre grid of issue 18: every manoeuvre mission of the library × latency profiles × predictors
× trackers, each (mission, tracker) cell flown by ``mission compare`` (``--jobs``, plus its zero-latency
reference), and one table of what the issue asks for: mean CLE, DP@20, AUC, time in view, lost
events, wrong-object time and the latency recovery.

    python benchmarks/manoeuvre_grid.py --out out/grid                      # the whole grid (hours)
    python benchmarks/manoeuvre_grid.py --out out/grid --missions turn90 --latency 45 \\
        --predictor none,pvtpp-m --tracker gt-noise --duration 4            # a tiny subset
    python benchmarks/manoeuvre_grid.py --out out/grid-pre --companion-set tracking.search_hint=pre-forecast

Missions are ``missions/library/manoeuvre-<name>.yaml`` (``--missions`` takes the names with or
without the prefix); ``--latency`` takes 45 / 71 / 166 (bare numbers: the emulated Jetson AGX Xavier profiles of
SiamRPN++ Mobile, SiamMask and SiamRPN++ R50) or anything ``mission compare --latency`` takes (``45ms``: a fixed 45 ms);
``--predictor`` and ``--tracker`` are repeated or comma-separated (``--predictors`` / ``--trackers`` still
work and warn); trackers: ``default`` (the mission's own) and ``gt-noise`` (the oracle with its default noise,
drift and dropouts). Writes ``OUT/<mission>/<tracker>/`` (the compare outputs) and
``OUT/manoeuvre_grid.csv`` / ``.md``; prints the table. Exit code 1 when a flight failed.
Run it inside a network namespace or with ``--port-base`` when other flights share the machine.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path
from typing import Any

from missions.compare import default_jobs, parse_list, write_table
from missions.recovery import read_recovery
from missions.report import QUALITY_COLUMNS
from pvtpp.cliutil import add_list_option, flat

LIBRARY_DIR = Path(__file__).resolve().parent.parent / "missions" / "library"
PREFIX = "manoeuvre-"
PREDICTORS = ("none", "kf", "pvtpp-m", "pvtpp-mv")
#: the issue's latency profiles by their nominal milliseconds
PROFILES = {"45": "xavier-siamrpn-mobile-v1", "71": "xavier-siammask-v1", "166": "xavier-siamrpn-r50-v1"}
DEFAULT_TRACKER = "default"
COLUMNS = (
    "mission",
    "tracker",
    "predictor",
    "latency",
    "cle_mean_px",
    *QUALITY_COLUMNS,
    "wrong_object_s",
    "recovery",
    "failure",
)


def mission_paths(names: list[str] | None) -> list[Path]:
    """The library's manoeuvre missions, or the named ones (``turn90`` or ``manoeuvre-turn90``)."""
    if names is None:
        paths = sorted(LIBRARY_DIR.glob(f"{PREFIX}*.yaml"))
    else:
        paths = [LIBRARY_DIR / f"{n if n.startswith(PREFIX) else PREFIX + n}.yaml" for n in names]
    missing = [p.stem for p in paths if not p.is_file()]
    if missing or not paths:
        known = ", ".join(p.stem.removeprefix(PREFIX) for p in sorted(LIBRARY_DIR.glob(f"{PREFIX}*.yaml")))
        raise SystemExit(f"error: no manoeuvre mission {', '.join(missing)} (known: {known})")
    return paths


def latency_arg(items: list[str]) -> str:
    return ",".join(PROFILES.get(t, t) for t in items)


def compare_argv(
    spec: Path, out: Path, tracker: str, args: argparse.Namespace, port_base: int | None
) -> list[str]:
    argv = [sys.executable, "-m", "missions.cli", "compare", str(spec), "--out", str(out)]
    argv += ["--predictor", ",".join(args.predictor), "--latency", latency_arg(args.latency)]
    argv += ["--jobs", str(args.jobs), "--land-wait-s", "1"]
    if tracker != DEFAULT_TRACKER:
        argv += ["--set", f"tracker.name={tracker}"]
    if args.duration is not None:
        argv += ["--set", f"duration_s={args.duration:g}"]
    for item in args.companion_set:
        argv += ["--companion-set", item]
    if port_base is not None:
        argv += ["--vehicle-port", str(port_base), "--gcs-port", str(port_base + 1)]
        argv += ["--camera-port", str(port_base + 2), "--zenoh", f"tcp/127.0.0.1:{port_base + 5}"]
    return argv


def cell_rows(mission: str, tracker: str, out: Path) -> list[dict[str, Any]]:
    """The grid rows of one compare (its zero-latency reference included, as ``none@0ms``)."""
    rows = []
    for r in read_recovery(out):
        row = {"mission": mission, "tracker": tracker, **r}
        rows.append({k: _value(row.get(k)) for k in COLUMNS})
    return rows


def _value(v: Any) -> Any:
    """A CSV cell as a number where it is one (the table formats numbers), None where empty."""
    if v in ("", None) or not isinstance(v, str):
        return None if v == "" else v
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line, ``predictor`` and ``tracker`` flattened to lists (their defaults filled in)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="output directory")
    ap.add_argument("--missions", type=parse_list, default=None, help="manoeuvre names (default: all)")
    ap.add_argument("--latency", type=parse_list, default=["45", "71", "166"], help="default 45,71,166")
    add_list_option(
        ap, "--predictor", parse_list, "predictor ids", deprecated=["--predictors"], default=PREDICTORS
    )
    trackers = (DEFAULT_TRACKER, "gt-noise")
    add_list_option(ap, "--tracker", parse_list, "tracker ids", deprecated=["--trackers"], default=trackers)
    ap.add_argument("--duration", type=float, default=None, help="follow seconds (default: the mission's)")
    ap.add_argument(
        "--companion-set",
        action="append",
        default=[],
        metavar="A.B=C",
        help="a companion config key of every flight, as in mission compare (repeatable)",
    )
    ap.add_argument(
        "--jobs", type=int, default=default_jobs(), help="flights at once (mission compare --jobs)"
    )
    ap.add_argument(
        "--port-base",
        type=int,
        default=None,
        help="first MAVLink port (zenoh: +5 and up); below the ephemeral range (Linux: 32768)",
    )
    args = ap.parse_args(argv)
    args.predictor = flat(args.predictor, PREDICTORS)
    args.tracker = flat(args.tracker, trackers)
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    rows: list[dict[str, Any]] = []
    failed = False
    for spec in mission_paths(args.missions):
        for tracker in args.tracker:
            out = args.out / spec.stem / tracker
            print(f"flying {spec.stem} with {tracker} -> {out}", file=sys.stderr, flush=True)
            out.mkdir(parents=True, exist_ok=True)
            with open(out / "compare.log", "w") as log:
                cmd = compare_argv(spec, out, tracker, args, args.port_base)
                rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, check=False).returncode
            if not (out / "recovery.csv").is_file():
                print(
                    f"error: {spec.stem} / {tracker}: mission compare exited {rc}, see {out}/compare.log",
                    file=sys.stderr,
                )
                failed = True
                continue
            failed |= rc != 0
            rows += cell_rows(spec.stem.removeprefix(PREFIX), tracker, out)
    if not rows:
        return 1
    title = "manoeuvre grid (lockstep; recovery = (CLE_none - CLE_p) / (CLE_none - CLE_zero))"
    write_table(rows, args.out / "manoeuvre_grid.csv", args.out / "manoeuvre_grid.md", title)
    print((args.out / "manoeuvre_grid.md").read_text())
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
