"""Soak benchmark: `flight-sim serve --realtime` + `companion run` for a long flight, sampled.

Prints, per sampling window, the companion's setpoint rate (command records in its flight log), its
resident memory and the flight log's size, then a summary: setpoint rate (median / worst window),
memory growth from the first to the last sample, log growth per minute.

    python benchmarks/soak_companion.py                  # 30 minutes (the issue's soak)
    python benchmarks/soak_companion.py --minutes 1      # a smoke run

The companion starts tracking on the simulator's ground-truth box (tracking.init_from_ground_truth),
so no ground station is needed; when the car leaves the geofence the companion holds, and the soak
goes on (a held companion still streams setpoints). Loopback only; every process started here is
ended here, by PID.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


def _rss_mib(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _count_commands(log: Path, offset: int) -> tuple[int, int, float | None]:
    """Command records appended since ``offset``: (count, new offset, last command time)."""
    if not log.exists():
        return 0, offset, None
    n, last = 0, None
    with log.open("rb") as f:
        f.seek(offset)
        data = f.read()
    end = data.rfind(b"\n") + 1  # a partial last line is read next time
    for line in data[:end].splitlines():
        if b'"type":"command"' in line and b'"velocity_body"' in line:
            n += 1
            last = json.loads(line).get("t_s", last)
    return n, offset + end, last


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    ap.add_argument("--minutes", type=float, default=30.0, help="soak length (wall minutes)")
    ap.add_argument("--sample-s", type=float, default=10.0, help="sampling window")
    ap.add_argument("--scenario", default="follow-car-v1")
    ap.add_argument("--port-base", type=int, default=29500, help="MAVLink port; zenoh on port-base + 3")
    ap.add_argument("--out", default="out/soak", help="folder for the logs")
    args = ap.parse_args()

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "flight_log.jsonl"
    log.unlink(missing_ok=True)
    pb = args.port_base
    seconds = args.minutes * 60.0
    env = dict(os.environ, MAVLINK20="1")
    sim = subprocess.Popen(
        [sys.executable, "-m", "flight_sim.cli", "serve", "--realtime", "--scenario", args.scenario,
         "--mavlink", f"udpout:127.0.0.1:{pb}", "--mavlink", f"udpout:127.0.0.1:{pb + 1}",
         "--zenoh-listen", f"tcp/127.0.0.1:{pb + 3}", "--duration", str(seconds + 30.0)],
        stdout=(out / "flight_sim.log").open("w"), stderr=subprocess.STDOUT, env=env,
    )  # fmt: skip
    comp = subprocess.Popen(
        [sys.executable, "-m", "companion.cli", "run", "--vehicle", f"udpin:127.0.0.1:{pb}",
         "--camera", f"zenoh://127.0.0.1:{pb + 3}", "--gcs", f"udpout:127.0.0.1:{pb + 2}",
         "--log", str(log), "--set", "tracking.init_from_ground_truth=true",
         "--set", "tracking.latency=xavier-siamrpn-mobile-v1", "--duration", str(seconds)],
        stdout=(out / "companion.log").open("w"), stderr=subprocess.STDOUT, env=env,
    )  # fmt: skip
    rows = []
    offset = 0
    t0 = time.monotonic()
    try:
        print(f"{'t_min':>6} {'setpoints/s':>11} {'rss_MiB':>8} {'log_MiB':>8}", flush=True)
        while comp.poll() is None and time.monotonic() - t0 < seconds + 60.0:
            time.sleep(args.sample_s)
            n, offset, _ = _count_commands(log, offset)
            rss = _rss_mib(comp.pid)
            size = log.stat().st_size / 2**20 if log.exists() else 0.0
            row = ((time.monotonic() - t0) / 60.0, n / args.sample_s, rss, size)
            rows.append(row)
            print(f"{row[0]:6.1f} {row[1]:11.1f} {rss or float('nan'):8.1f} {size:8.2f}", flush=True)
    finally:
        for p in (comp, sim):  # only the processes started here, by PID
            if p.poll() is None:
                p.terminate()
        for p in (comp, sim):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    # the first window holds the start-up, a window the companion did not live through its end
    steady = [r for r in rows[1:] if r[1] > 0 and r[2] is not None] or rows
    if not steady:
        print("no samples: the companion ended at once (see out/soak/companion.log)")
        return 1
    rates = [r[1] for r in steady]
    rss = [r[2] for r in steady if r[2] is not None]
    minutes = steady[-1][0] - steady[0][0] or 1.0
    print()
    print("| soak | value |")
    print("|---|---|")
    print(f"| length | {rows[-1][0]:.1f} min ({len(rows)} windows of {args.sample_s:g} s) |")
    print(f"| setpoint rate | median {statistics.median(rates):.1f} /s, worst window {min(rates):.1f} /s |")
    if rss:
        print(f"| companion memory | {rss[0]:.0f} → {rss[-1]:.0f} MiB ({rss[-1] - rss[0]:+.1f} MiB) |")
    print(f"| flight log | {steady[-1][3]:.1f} MiB, {(steady[-1][3] - steady[0][3]) / minutes:.2f} MiB/min |")
    print(f"| companion exit code | {comp.returncode} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
