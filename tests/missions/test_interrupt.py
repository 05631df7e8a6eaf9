"""Ctrl-C on `mission run` with the real simulator and companion: both stop, nothing is left over."""

import json
import os
import subprocess
import sys
import time

from missions.demo import library_spec_path
from tests.processes import interrupt, reaped


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def test_ctrl_c_stops_everything_and_still_writes_the_summary(tmp_path):
    out = tmp_path / "out"
    cmd = [
        sys.executable, "-m", "missions.cli", "run", str(library_spec_path("follow-car")),
        "--set", "tracker.name=opencv-mil-v1", "--out", str(out),
        "--vehicle-port", "14890", "--gcs-port", "14891", "--camera-port", "14892",
        "--zenoh", "tcp/127.0.0.1:17690",
    ]  # fmt: skip
    env = {**os.environ, "MAVLINK20": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    lines = []
    t_end = time.monotonic() + 120
    with reaped(proc):
        for line in proc.stdout:
            lines.append(line)
            if "phase follow" in line or time.monotonic() > t_end:
                break
        assert any("phase follow" in ln for ln in lines), "".join(lines[-30:])
        time.sleep(1.0)
        rest, _ = interrupt(proc, 60)
    assert proc.returncode == 130, rest[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["failure"]["kind"] == "interrupted" and s["failure"]["phase"] == "follow"
    assert s["frames"]["evaluated"] > 0 and s["cle_mean_px"] is not None  # what was flown is scored
    run = json.loads((out / "run.json").read_text())
    pids = [p["pid"] for p in run["processes"]]
    assert len(pids) == 2 and not any(_alive(p) for p in pids)
