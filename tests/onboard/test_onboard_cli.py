"""On the onboard install (the 3.8 run of the selection; the main suite runs it on 3.11 with the
extras blocked): ``companion run --help`` answers and ``companion doctor`` runs every check, naming
what fails on this machine (no autopilot, no camera, no torch for the default tracker)."""

from __future__ import annotations

import sys

from tests.blocked_imports import NOT_ONBOARD, run_without

_CLI = "from companion.cli import main\nsys.exit(main())\n"


def test_companion_run_help_answers():
    out = run_without(NOT_ONBOARD, _CLI, args=["run", "--help"])
    assert out.returncode == 0, out.stderr.decode()
    assert b"--vehicle" in out.stdout and b"--print-config" in out.stdout


def test_companion_doctor_runs_every_check_and_names_the_failures(tmp_path):
    args = [
        "doctor",
        "--vehicle",
        "udpin:127.0.0.1:47396",  # nobody sends a HEARTBEAT there
        "--camera",
        str(tmp_path / "missing.mp4"),
        "--timeout",
        "0.3",
        "--set",
        f"log.path={tmp_path / 'flight.jsonl'}",
    ]
    out = run_without(NOT_ONBOARD, _CLI, args=args)
    lines = out.stdout.decode().splitlines()
    assert out.returncode == 1, out.stdout.decode() + out.stderr.decode()
    verdicts = {line.split()[1]: line.split()[0] for line in lines if line.startswith(("ok", "FAIL"))}
    assert list(verdicts) == ["python", "runtime", "weights", "clock", "log", "board", "vehicle", "camera"]
    assert verdicts["board"] == "ok"  # not a Jetson here
    python = next(line for line in lines if line.split()[1:2] == ["python"])
    assert python.startswith("ok") and f"Python {sys.version_info[0]}.{sys.version_info[1]}." in python
    failed = [name for name, verdict in verdicts.items() if verdict == "FAIL"]
    assert {"vehicle", "camera"} <= set(failed)
    assert lines[-1] == f"companion doctor: {len(failed)} check(s) failed: {', '.join(failed)}"
