"""Start ``flight-sim serve --lockstep`` and ``companion run --lockstep`` as a user does, together.

Both end-to-end lockstep tests fly through :func:`fly_pair`: the sim in the background, the
companion in the foreground, the sim killed only when it outlives the companion and its own wait.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class PairRun:
    companion: subprocess.CompletedProcess
    sim_returncode: int
    sim_output: str

    def check(self) -> None:
        """Both processes exited 0 (the failing one's output in the message)."""
        assert self.sim_returncode == 0, self.sim_output
        assert self.companion.returncode == 0, self.companion.stdout + self.companion.stderr


def fly_pair(
    sim_args: list[str], companion_args: list[str], companion_timeout_s: float, sim_timeout_s: float
) -> PairRun:
    """``flight-sim SIM_ARGS`` and ``companion COMPANION_ARGS`` from the repository root, MAVLink 2."""
    env = {**os.environ, "MAVLINK20": "1"}
    sim = subprocess.Popen(
        [sys.executable, "-m", "flight_sim.cli", *sim_args],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        comp = subprocess.run(
            [sys.executable, "-m", "companion.cli", *companion_args],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=companion_timeout_s,
        )  # fmt: skip
        out, _ = sim.communicate(timeout=sim_timeout_s)
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
    return PairRun(comp, sim.returncode, out)
