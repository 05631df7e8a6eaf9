"""Start-up cost of the project's processes with and without compiled bytecode (``make bytecode``).

Each process of a mission (the simulator, the companion, the mission runner) and of many tests starts
by importing the project's modules. Where ``PYTHONDONTWRITEBYTECODE`` is set and the project is an
editable install, nothing writes their bytecode, so every process compiles them again.

The benchmark copies the project's packages (tracked files of ``companion``, ``flight_sim``,
``missions``, ``pvtpp``) into a temporary folder and times, in a fresh interpreter each time,
each process's start-up (its command with ``--help``: the CLI's imports and parser) and the
companion's tracker modules:
``cold`` with no ``__pycache__`` (and ``PYTHONDONTWRITEBYTECODE=1``), ``warm`` after ``compileall``.
Runs alternate cold / warm; the table gives the median, min and max wall seconds per process and
the ratio of the medians, measured side by side in one run.

    python -m benchmarks.bench_startup [--repeats 5]   (from the repository root)
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("companion", "flight_sim", "missions", "pvtpp")

#: each process's command line up to its first work (``--help`` of the command a mission starts:
#: the CLI's imports and argument parser), and what the companion imports to build its default
#: tracker before its first frame
PROCESSES = {
    "companion run --help": ["-m", "companion.cli", "run", "--help"],
    "flight-sim serve --help": ["-m", "flight_sim.cli", "serve", "--help"],
    "mission run --help": ["-m", "missions.cli", "run", "--help"],
    "companion's tracker": ["-c", "import companion.factory, pvtpp.trackers.siamrpn_adaptive"],
}


def _copy_sources(dest: Path) -> None:
    files = subprocess.run(
        ["git", "ls-files", *PACKAGES], cwd=ROOT, check=True, capture_output=True, text=True
    ).stdout.split()
    for rel in files:
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)


def _drop_bytecode(tree: Path) -> None:
    for cache in tree.rglob("__pycache__"):
        shutil.rmtree(cache)


def _time_start(tree: Path, args: list[str]) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1", MAVLINK20="1")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *args], cwd=tree, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=5, help="cold / warm pairs per process")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
        tree = Path(tmp)
        _copy_sources(tree)
        times: dict[str, dict[str, list[float]]] = {name: {"cold": [], "warm": []} for name in PROCESSES}
        for _ in range(args.repeats):
            for name, command in PROCESSES.items():
                _drop_bytecode(tree)
                times[name]["cold"].append(_time_start(tree, command))
                subprocess.run(
                    [sys.executable, "-m", "compileall", "-q", *PACKAGES],
                    cwd=tree,
                    check=True,
                    capture_output=True,
                )
                times[name]["warm"].append(_time_start(tree, command))
    print(
        f"| process | cold s (median, min-max) | warm s (median, min-max) | warm / cold | repeats {args.repeats} |"
    )
    print("|---|---|---|---|---|")
    for name, t in times.items():
        cold, warm = statistics.median(t["cold"]), statistics.median(t["warm"])
        print(
            f"| {name} | {cold:.3f} ({min(t['cold']):.3f}-{max(t['cold']):.3f}) | "
            f"{warm:.3f} ({min(t['warm']):.3f}-{max(t['warm']):.3f}) | {warm / cold:.2f} | |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
