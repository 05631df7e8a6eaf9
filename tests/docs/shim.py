"""What a doc's ``pvtpp`` / ``mission`` / ``companion`` / ``flight-sim`` / ``python`` runs in
tests/docs: the real command, shrunk to test size.

``python shim.py TOOL ARGS...`` runs ``TOOL ARGS...`` with the extra arguments of :data:`SHRINK`
appended (later options win in argparse; a later ``--set`` wins over an earlier one), unless
``DOCTEST_SHRINK=0`` (the docs' full sizes). With ``DOCTEST_PRINT_CONFIG=1`` a tool's command gets
``--print-config`` instead: its options are checked and nothing is flown or served.
"""

from __future__ import annotations

import os
import sys

#: the console scripts and the modules they run (pyproject's [project.scripts])
TOOLS = {
    "pvtpp": "pvtpp.cli",
    "companion": "companion.cli",
    "flight-sim": "flight_sim.cli",
    "mission": "missions.cli",
}

#: (tool, sub-command words or a script path...) -> arguments appended at test size
SHRINK: dict[tuple[str, ...], tuple[str, ...]] = {
    ("pvtpp", "bench", "demo"): ("--sequences", "2", "--frames", "60"),
    ("pvtpp", "bench", "run"): ("--synthetic-sequences", "2", "--synthetic-frames", "60"),
    ("pvtpp", "train"): (
        "--set", "optim.epochs=1", "--set", "sampling.samples_per_epoch=256",
        "--set", "data.synthetic.n_sequences=8", "--set", "data.synthetic.n_frames=120", "--no-progress",
    ),
    ("pvtpp", "tracker", "eval"): ("--sequences", "2", "--frames", "12", "--no-progress"),
    ("pvtpp", "profile"): ("--frames", "6"),
    ("flight-sim", "dataset"): ("--frames", "6"),
    ("flight-sim", "render"): ("--duration", "0.3"),
    ("mission", "run"): ("--set", "duration_s=2", "--land-wait-s", "2"),
    ("mission", "compare"): ("--set", "duration_s=2", "--land-wait-s", "2"),
    ("mission", "sweep"): ("--set", "duration_s=2"),
    ("mission", "demo"): ("--duration", "2", "--land-wait-s", "2"),
    ("python", "benchmarks/bench_elae.py"): ("--trackers", "2", "--sequences", "2", "--frames", "60", "--repeats", "1"),
    ("python", "benchmarks/bench_flight_sim.py"): ("--seconds", "1", "--steps", "600", "--repeats", "1"),
    ("python", "benchmarks/bench_trackers.py"): ("--frames", "5"),
    ("python", "benchmarks/bench_mission.py"): ("--sim-seconds", "1", "--follow-s", "2", "--skip-demo"),
    ("python", "benchmarks/manoeuvre_grid.py"): ("--duration", "2"),
    ("python", "benchmarks/bench_startup.py"): ("--repeats", "1"),
}  # fmt: skip

#: commands that take --print-config
PRINT_CONFIG = {("flight-sim", "serve"), ("companion", "run"), ("mission", "run"), ("mission", "compare"),
                ("mission", "demo"), ("mission", "sweep"), ("pvtpp", "train")}  # fmt: skip


def _words(args: list[str]) -> list[str]:
    """The leading words of a command line (its sub-commands, or the script it runs)."""
    out = []
    for a in args:
        if a.startswith("-"):
            break
        out.append(a)
    return out


def extra_args(tool: str, args: list[str], env: dict[str, str]) -> list[str]:
    words = _words(args)
    if env.get("DOCTEST_PRINT_CONFIG") == "1":
        for key in PRINT_CONFIG:
            if key[0] == tool and words[: len(key) - 1] == list(key[1:]):
                return ["--print-config"]
        raise SystemExit(
            f"doc-test: {tool} {' '.join(words)} has no --print-config (mark the block otherwise)"
        )
    if env.get("DOCTEST_SHRINK", "1") == "0":
        return []
    for key, extra in SHRINK.items():
        if key[0] == tool and words[: len(key) - 1] == list(key[1:]):
            return list(extra)
    return []


def main(argv: list[str]) -> None:
    tool, args = argv[0], argv[1:]
    extra = extra_args(tool, args, dict(os.environ))
    if tool == "python":
        if args[:1] == ["-m"] and len(args) > 1 and args[1] in TOOLS.values():  # python -m missions.cli ...
            name = next(k for k, v in TOOLS.items() if v == args[1])
            extra = extra_args(name, args[2:], dict(os.environ))
        os.execv(sys.executable, [sys.executable, *args, *extra])
    os.execv(sys.executable, [sys.executable, "-m", TOOLS[tool], *args, *extra])


if __name__ == "__main__":
    main(sys.argv[1:])
