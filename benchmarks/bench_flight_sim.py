"""Vehicle-side speed: physics steps per second and the real-time factor of ``serve --lockstep``.

Measured side by side in one run (medians over ``--repeats``):

* JSBSim ``fdm.run()`` alone vs the full physics step (rotor lag + wind/gusts + JSBSim + state
  read-back) vs physics step + autopilot control cascade;
* ``SimServer`` in free lockstep (no participant attached) for ``--seconds`` of simulated time, with
  MAVLink telemetry only and with camera frames rendered and published over zenoh.

    python benchmarks/bench_flight_sim.py [--seconds 10] [--repeats 3] [--scenario follow-car-v0]
"""

from __future__ import annotations

import argparse
import statistics
import time

from flight_sim.autopilot import Autopilot, FlightMode, Setpoint
from flight_sim.dynamics import MultirotorDynamics, RotorCommand
from flight_sim.scene.scenarios import WindSpec
from flight_sim.serve import ServeConfig, SimServer


def _physics(n: int, repeats: int) -> dict[str, float]:
    out: dict[str, list[float]] = {"jsbsim run() only": [], "physics step": [], "physics + autopilot": []}
    for _ in range(repeats):
        d = MultirotorDynamics(300, start_ned_m=(0.0, 0.0, -20.0), wind=WindSpec((3.0, 1.0), 1.0), seed=1)
        fdm = d._fdm
        t0 = time.perf_counter()
        for _ in range(n):
            fdm.run()
        out["jsbsim run() only"].append(n / (time.perf_counter() - t0))

        d = MultirotorDynamics(300, start_ned_m=(0.0, 0.0, -20.0), wind=WindSpec((3.0, 1.0), 1.0), seed=1)
        h = d.hover_thrust_per_rotor_n
        cmd = RotorCommand((h, h, h, h))
        t0 = time.perf_counter()
        for _ in range(n):
            d.step(cmd)
        out["physics step"].append(n / (time.perf_counter() - t0))

        d = MultirotorDynamics(300, start_ned_m=(0.0, 0.0, -20.0), wind=WindSpec((3.0, 1.0), 1.0), seed=1)
        ap = Autopilot("px4")
        ap.start_airborne(d.state)
        s = d.state
        ap.submit_setpoint(Setpoint(s.t_ns, velocity_ned_m_s=(4.0, 1.0, 0.0), yaw_rate_rad_s=0.1))
        ap.set_mode(FlightMode.OFFBOARD, s)
        t0 = time.perf_counter()
        for i in range(n):
            if i % 15 == 0:
                ap.submit_setpoint(Setpoint(s.t_ns, velocity_ned_m_s=(4.0, 1.0, 0.0), yaw_rate_rad_s=0.1))
            s = d.step(ap.update(s))
        out["physics + autopilot"].append(n / (time.perf_counter() - t0))
    return {k: statistics.median(v) for k, v in out.items()}


def _lockstep(seconds: float, repeats: int, scenario: str, camera: bool, port: int) -> dict[str, float]:
    rtf, frames = [], []
    for r in range(repeats):
        srv = SimServer(
            ServeConfig(
                scenario=scenario,
                mode="lockstep",
                camera=camera,
                duration_s=seconds,
                mavlink=(f"udpout:127.0.0.1:{port + r}",),
                zenoh_listen=(f"tcp/127.0.0.1:{17540 + r + (5 if camera else 0)}",),
            )
        )
        try:
            stats = srv.run()
        finally:
            srv.close()
        rtf.append(stats.real_time_factor)
        frames.append(stats.frames / stats.wall_s if stats.wall_s > 0 else 0.0)
    return {"rtf": statistics.median(rtf), "frames_per_wall_s": statistics.median(frames)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per lockstep run")
    ap.add_argument("--steps", type=int, default=30_000, help="physics steps per physics run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenario", default="follow-car-v0")
    args = ap.parse_args()

    phys = _physics(args.steps, args.repeats)
    print(f"physics at 300 Hz, {args.steps} steps, median of {args.repeats}")
    print(f"{'what':<28}{'steps/s':>12}{'x real time':>14}")
    for k, v in phys.items():
        print(f"{k:<28}{v:>12,.0f}{v / 300:>14.1f}")
    print()
    print(f"serve --lockstep, no companion, {args.seconds:g} s simulated, median of {args.repeats}")
    print(f"{'what':<28}{'x real time':>12}{'frames/s':>14}")
    for label, camera, port in (
        ("MAVLink only (--no-camera)", False, 14690),
        ("MAVLink + camera 30 fps", True, 14695),
    ):
        r = _lockstep(args.seconds, args.repeats, args.scenario, camera, port)
        print(f"{label:<28}{r['rtf']:>12.1f}{r['frames_per_wall_s']:>14.1f}")


if __name__ == "__main__":
    main()
