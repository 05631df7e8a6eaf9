"""How fast missions fly: the × real time of the lockstep loop, from the simulator alone to the
whole closed loop, and the wall time of the demo. One run, one table, medians of ``--repeats``:

* ``sim alone, no camera`` / ``sim alone, camera``: ``flight-sim serve --lockstep`` with no
  participant for ``--sim-seconds`` of simulated time (start-up excluded: the server's own count);
* ``sim + companion, gt-noise`` / ``sim + companion, default tracker``: the library's follow-car
  mission (``--mission``) flown by ``mission run`` with ``--follow-s`` of follow time; the × real
  time is the simulated time from the first tick to the land command over the wall time between
  them (start-up and teardown excluded), the wall column is the whole run, command to summary;
  the CLE column says whether the tracker tracked (a mission that never tracked reports its
  failure or a CLE far above the default tracker's);
* ``mission demo --jobs J``: ``python -m missions.cli demo`` (the default: none vs pvtpp-m, plus
  the zero-latency reference), command to exit, for each J of ``--demo-jobs`` (side by side).

    python benchmarks/bench_mission.py [--repeats 1] [--demo-jobs 1,2] [--port-base 15500]
"""

from __future__ import annotations

import argparse
import logging
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from missions.compare import default_jobs, parse_list
from missions.demo import library_spec_path
from missions.launch import RunnerOptions, RunnerPorts
from missions.runner import run_mission
from missions.spec import load_spec, validate_spec

_PHASE = re.compile(r"phase (\w+) at sim t=([0-9.]+) s")
_SIM_DONE = re.compile(r"([0-9.]+) s simulated in ([0-9.]+) s wall")


@dataclass(frozen=True)
class Row:
    what: str
    x_real_time: float | None
    wall_s: float | None
    note: str = ""


def sim_alone(seconds: float, camera: bool, scenario: str, port: int) -> float:
    """× real time of ``flight-sim serve --lockstep`` (its own process) without any participant,
    from the simulated and wall seconds it reports at the end."""
    argv = [sys.executable, "-m", "flight_sim.cli", "serve", "--lockstep", "--duration", f"{seconds:g}"]
    argv += ["--scenario", scenario, "--mavlink", f"udpout:127.0.0.1:{port}"]
    argv += ["--zenoh-listen", f"tcp/127.0.0.1:{port + 3}"] + ([] if camera else ["--no-camera"])
    proc = subprocess.run(argv, env=_env(), capture_output=True, text=True, check=False)
    m = _SIM_DONE.search(proc.stdout)
    if proc.returncode != 0 or m is None:
        raise RuntimeError(
            f"{' '.join(argv)} failed ({proc.returncode}): {(proc.stdout + proc.stderr)[-500:]}"
        )
    return float(m.group(1)) / float(m.group(2))


def _env() -> dict[str, str]:
    return {**os.environ, "MAVLINK20": "1"}


class _PhaseTimes(logging.Handler):
    """(wall, phase, sim t) of the flight's phase changes, read from its log."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.events: list[tuple[float, str, float]] = []

    def emit(self, record: logging.LogRecord) -> None:
        m = _PHASE.match(record.getMessage())
        if m:
            self.events.append((record.created, m.group(1), float(m.group(2))))


def fly(mission: str, follow_s: float, tracker: str | None, out: Path, port: int) -> tuple[float, float, str]:
    """(× real time of connect -> land, wall s command -> summary, note) of one mission."""
    path = library_spec_path(mission)
    sets = [f"duration_s={follow_s}"] + ([f"tracker.name={tracker}"] if tracker else [])
    spec = validate_spec(load_spec(path, sets), str(path))
    phases = _PhaseTimes()
    flight_log = logging.getLogger("missions.flight")
    flight_log.addHandler(phases)
    flight_log.setLevel(logging.INFO)
    t0 = time.perf_counter()
    try:
        res = run_mission(
            spec, out, RunnerOptions(ports=RunnerPorts.block(port, port + 3), land_timeout_sim_s=3.0)
        )
    finally:
        flight_log.removeHandler(phases)
    wall = time.perf_counter() - t0
    by = {name: (w, t) for w, name, t in phases.events}
    rtf = float("nan")
    if "connect" in by and "land" in by and by["land"][0] > by["connect"][0]:
        rtf = (by["land"][1] - by["connect"][1]) / (by["land"][0] - by["connect"][0])
    s = res.summary
    if s.get("failure"):
        note = f"failed: {s['failure'].get('kind')} {s['failure'].get('message', '')}".strip()
    else:
        cle = s.get("cle_mean_px")
        note = (
            f"mean CLE {cle:.2f} px, DP@20 {s['dp20']:.2f}, in view {s['target_in_view_ratio']:.2f}"
            if cle is not None
            else "no CLE"
        )
    return rtf, wall, note


def demo(jobs: int, out: Path, port: int) -> tuple[float, str]:
    argv = [sys.executable, "-m", "missions.cli", "demo", "--out", str(out), "--jobs", str(jobs)]
    argv += ["--vehicle-port", str(port), "--gcs-port", str(port + 1), "--camera-port", str(port + 2)]
    argv += ["--zenoh", f"tcp/127.0.0.1:{port + 3}"]
    t0 = time.perf_counter()
    proc = subprocess.run(argv, env=_env(), capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    return wall, "ok" if proc.returncode == 0 else f"exit {proc.returncode}: {proc.stderr[-300:]}"


def _median(values: list[float]) -> float | None:
    finite = [v for v in values if v == v]
    return statistics.median(finite) if finite else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1, help="runs of each row (the median is shown)")
    ap.add_argument("--sim-seconds", type=float, default=10.0, help="simulated seconds of the sim-alone rows")
    ap.add_argument("--follow-s", type=float, default=15.0, help="follow time of the mission rows")
    ap.add_argument("--mission", default="follow-car", help="library mission of the mission rows")
    ap.add_argument("--scenario", default="follow-car-v1", help="scenario of the sim-alone rows")
    ap.add_argument(
        "--demo-jobs",
        type=parse_list,
        default=["1", str(default_jobs())],
        help="comma-separated --jobs of the demo rows (default: 1 and the core count)",
    )
    ap.add_argument("--port-base", type=int, default=15500, help="first port (20 per row, 100 per demo)")
    ap.add_argument("--skip-demo", action="store_true", help="leave out the demo row")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)

    rows: list[Row] = []
    port = args.port_base
    for label, camera in (("sim alone, no camera", False), ("sim alone, camera 640x480@30", True)):
        rtf = [sim_alone(args.sim_seconds, camera, args.scenario, port + 5 * r) for r in range(args.repeats)]
        rows.append(Row(label, _median(rtf), None, f"{args.sim_seconds:g} s simulated"))
        port += 20
    with tempfile.TemporaryDirectory(prefix="bench_mission.") as tmp:
        for label, tracker in (
            ("sim + companion, gt-noise", "gt-noise"),
            ("sim + companion, default tracker", None),
        ):
            runs = [
                fly(args.mission, args.follow_s, tracker, Path(tmp, f"{tracker}-{r}"), port + 5 * r)
                for r in range(args.repeats)
            ]
            rows.append(Row(label, _median([r[0] for r in runs]), _median([r[1] for r in runs]), runs[-1][2]))
            port += 20
        for jobs in [] if args.skip_demo else sorted({int(j) for j in args.demo_jobs}):
            demos = [demo(jobs, Path(tmp, f"demo{jobs}-{r}"), port + 100 * r) for r in range(args.repeats)]
            rows.append(
                Row(f"mission demo --jobs {jobs}", None, _median([d[0] for d in demos]), demos[-1][1])
            )
            port += 100 * args.repeats

    print(
        f"bench_mission: {args.mission}, follow {args.follow_s:g} s, median of {args.repeats}, {os.cpu_count()} cores"
    )
    print(f"{'what':<36}{'x real time':>12}{'wall s':>9}  note")
    for r in rows:
        x = "-" if r.x_real_time is None else f"{r.x_real_time:.2f}"
        w = "-" if r.wall_s is None else f"{r.wall_s:.1f}"
        print(f"{r.what:<36}{x:>12}{w:>9}  {r.note}")


if __name__ == "__main__":
    main()
