"""Fly the closed-loop training set of P_M (``data.source: flight-logs`` of ``pvtpp train``).

Each flight is a seeded mission written here (never one of the evaluation missions of
``missions/library/``): the gusty road and shaky gimbal of ``follow-car-v1`` with a car on a
``random`` route of its own seed (legs of 20-70 m, turns of 20-120 degrees, braking, slow stretches
and stops), 6-13 m/s, one of the 45 / 71 / 166 ms latency profiles, and one of the trackers
(``gt-noise`` flies without the torch tracker; ``siamrpn-tiny-v1`` / ``-v2`` give their real boxes, so
the training noise is theirs). Every run folder gets ``camera.json``: the scenario camera's focal
lengths and principal point (what the frame headers carry in flight; the ground truth does not record them), which
the flight-log source needs to write the target's direction as stabilised pixels.

    python benchmarks/flight_training_set.py --out out/pm-flights              # the shipped set
    python benchmarks/flight_training_set.py --out out/x --flights 2 --duration 4   # a tiny one

The shipped ``pvtpp-m-v2`` (``pvtpp/predictors/weights/pvtpp_m_v2.yaml``) was trained on the default
set. Flights are lockstep (bit-for-bit reproducible); run it inside a network namespace or give
``--port-base`` when other flights share the machine. Exit code 1 when a flight failed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from pvtpp.records.mission import CAMERA

#: the issue's latency profiles, cycled through the flights
PROFILES = ("xavier-siamrpn-mobile-v1", "xavier-siammask-v1", "xavier-siamrpn-r50-v1")
#: the trackers, cycled through the flights (gt-noise twice: the cheap one)
TRACKERS = ("gt-noise", "siamrpn-tiny-v1", "gt-noise", "siamrpn-tiny-v2")
SCENARIO = "follow-car-v1"
#: seeds of the training flights: the evaluation missions use 1-20
FIRST_SEED = 1001


@dataclass(frozen=True)
class TrainingFlight:
    name: str
    seed: int
    tracker: str
    latency_profile: str
    speed_m_s: float
    heading_deg: float
    corner_radius_m: float

    def spec(self, duration_s: float) -> dict:
        path = {
            "type": "random",
            "seed": self.seed,
            "speed_m_s": self.speed_m_s,
            "heading_deg": self.heading_deg,
            "corner_radius_m": self.corner_radius_m,
            "accel_m_s2": 3.0,
            "decel_m_s2": 5.0,
        }
        return {
            "name": self.name,
            "seed": self.seed,
            "duration_s": duration_s,
            "scenario": SCENARIO,
            "target": {"path": path},
            "tracker": {"name": self.tracker},
            "latency": {"profile": self.latency_profile},
            "predictor": {"name": "pvtpp-m"},
            "control": {"standoff_m": 20, "altitude_m": 25, "geofence_radius_m": 600},
            "clock": "lockstep",
        }


def training_flights(n: int, first_seed: int = FIRST_SEED) -> list[TrainingFlight]:
    """The ``n`` flights of the set: routes, speeds and headings drawn from each flight's seed."""
    out = []
    for i in range(n):
        seed = first_seed + i
        rng = np.random.default_rng(seed)
        out.append(
            TrainingFlight(
                name=f"pm-train-{seed}",
                seed=seed,
                tracker=TRACKERS[i % len(TRACKERS)],
                latency_profile=PROFILES[i % len(PROFILES)],
                speed_m_s=round(float(rng.uniform(6.0, 13.0)), 2),
                heading_deg=round(float(rng.uniform(0.0, 360.0)), 1),
                corner_radius_m=round(float(rng.uniform(5.0, 12.0)), 1),
            )
        )
    return out


def camera_json(scenario: str) -> dict:
    """The scenario camera's focal lengths and principal point, as the simulator's frame headers
    carry them (``pvtpp.records.mission.read_camera`` reads them back)."""
    from companion.wire import CameraIntrinsics
    from flight_sim.scene.scenarios import get_scenario

    cam = get_scenario(scenario).camera
    intr = CameraIntrinsics.from_hfov(cam.width_px, cam.height_px, cam.hfov_deg)
    return {k: getattr(intr, k) for k in ("fx_px", "fy_px", "cx_px", "cy_px")}


def port_args(port_base: int | None) -> list[str]:
    if port_base is None:
        return []
    return [
        "--vehicle-port",
        str(port_base),
        "--gcs-port",
        str(port_base + 1),
        "--camera-port",
        str(port_base + 2),
        "--zenoh",
        f"tcp/127.0.0.1:{port_base + 5}",
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="output folder (one run folder per flight)")
    ap.add_argument("--flights", type=int, default=24, help="number of flights (default: 24)")
    ap.add_argument("--duration", type=float, default=20.0, help="follow seconds per flight (default: 20)")
    ap.add_argument("--first-seed", type=int, default=FIRST_SEED, help=f"default: {FIRST_SEED}")
    ap.add_argument("--port-base", type=int, default=None, help="first MAVLink port (zenoh: +5)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    camera = camera_json(SCENARIO)
    failed = False
    for flight in training_flights(args.flights, args.first_seed):
        run = args.out / flight.name
        spec_path = args.out / f"{flight.name}.yaml"
        spec_path.write_text(yaml.safe_dump(flight.spec(args.duration), sort_keys=False))
        print(
            f"flying {flight.name} ({flight.tracker}, {flight.latency_profile})", file=sys.stderr, flush=True
        )
        argv_run = [sys.executable, "-m", "missions.cli", "run", str(spec_path), "--out", str(run)]
        rc = subprocess.call([*argv_run, "--land-wait-s", "1", *port_args(args.port_base)])
        (run / CAMERA).write_text(json.dumps(camera, indent=1) + "\n")
        if rc != 0:
            print(f"{flight.name}: mission exited with {rc}", file=sys.stderr, flush=True)
            failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
