"""Vehicle-side speed: physics steps per second and the real-time factor of ``serve --lockstep``.

Measured side by side in one run (medians over ``--repeats``):

* JSBSim ``fdm.run()`` alone vs the full physics step (rotor lag + wind/gusts + JSBSim + state
  read-back) vs physics step + autopilot control cascade;
* ``SimServer`` in free lockstep (no participant attached) for ``--seconds`` of simulated time, with
  MAVLink telemetry only, with camera frames rendered and published over zenoh, and the same with
  ``render_overlap``; "x per CPU s" is simulated time over the process's CPU time in the run;
* the lockstep's start wait: from a mission's two participants being there to tick 0.

    python benchmarks/bench_flight_sim.py [--seconds 10] [--repeats 3] [--scenario follow-car-v0]
"""

from __future__ import annotations

import argparse
import statistics
import threading
import time

from companion.lockstep import LockstepParticipant, TickHandler, TickReply
from flight_sim.autopilot import Autopilot, FlightMode, Setpoint
from flight_sim.dynamics import MultirotorDynamics, RotorCommand
from flight_sim.lockstep import Lockstep
from flight_sim.lockstep import Participant as LsParticipant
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


def _lockstep(
    seconds: float, repeats: int, scenario: str, camera: bool, port: int, overlap: bool = False
) -> dict[str, float]:
    rtf, frames, cpu_rtf = [], [], []
    for r in range(repeats):
        srv = SimServer(
            ServeConfig(
                scenario=scenario,
                mode="lockstep",
                camera=camera,
                duration_s=seconds,
                mavlink=(f"udpout:127.0.0.1:{port + r}",),
                zenoh_listen=(f"tcp/127.0.0.1:{17540 + r + (5 if camera else 0) + (10 if overlap else 0)}",),
                render_overlap=overlap,
            )
        )
        try:
            c0 = time.process_time()
            stats = srv.run()
            cpu_s = time.process_time() - c0
        finally:
            srv.close()
        rtf.append(stats.real_time_factor)
        frames.append(stats.frames / stats.wall_s if stats.wall_s > 0 else 0.0)
        cpu_rtf.append(stats.sim_s / cpu_s if cpu_s > 0 else 0.0)
    return {
        "rtf": statistics.median(rtf),
        "frames_per_wall_s": statistics.median(frames),
        "cpu_rtf": statistics.median(cpu_rtf),
    }


class _Once(TickHandler):
    def on_tick(self, tick, stats):
        return TickReply(finished=True)


def _start_wait(repeats: int, port: int) -> list[float]:
    """Wall seconds of the simulator's start wait (:meth:`Lockstep.wait_for_participants`) with a
    mission's two participants on their own zenoh sessions (127.0.0.1): the ground station (done
    publisher only, ready once the sim's lockstep listens) and the companion (tick subscriber, run
    loop), started as a mission starts them."""
    import zenoh

    from companion.wire import zenoh_config

    out = []
    for r in range(repeats):
        endpoint = f"tcp/127.0.0.1:{port + r}"
        sim = zenoh.open(zenoh_config(listen=[endpoint]))
        comp, gs = (zenoh.open(zenoh_config(connect=[endpoint])) for _ in range(2))
        lockstep = Lockstep(
            sim, [LsParticipant("companion"), LsParticipant("mission", 255, 190)], timeout_s=30
        )
        mission = LockstepParticipant(gs, participant="mission", participant_id=2, wait_s=5.0, listen=False)
        while not mission.sim_listening:  # what missions.drive.wait_sim_lockstep waits for
            time.sleep(0.001)
        mission.say_ready()
        companion = LockstepParticipant(
            comp, participant="companion", participant_id=1, wait_s=5.0, ready=True
        )
        th = threading.Thread(target=companion.run, args=(_Once(),), daemon=True)
        t0 = time.perf_counter()
        th.start()
        lockstep.wait_for_participants()
        out.append(time.perf_counter() - t0)
        th.join(10.0)
        for closable in (lockstep, companion, mission, sim, comp, gs):
            closable.close()
    return out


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
    print(f"{'what':<36}{'x real time':>12}{'frames/s':>10}{'x per CPU s':>13}")
    for label, camera, port, overlap in (
        ("MAVLink only (--no-camera)", False, 14690, False),
        ("MAVLink + camera 30 fps", True, 14695, False),
        ("MAVLink + camera, --render-overlap", True, 14700, True),
    ):
        r = _lockstep(args.seconds, args.repeats, args.scenario, camera, port, overlap)
        print(f"{label:<36}{r['rtf']:>12.1f}{r['frames_per_wall_s']:>10.1f}{r['cpu_rtf']:>13.1f}")
    waits = _start_wait(args.repeats, 17560)
    print()
    print(
        f"lockstep start wait (two participants that say ready), median of {args.repeats}: "
        f"{statistics.median(waits) * 1e3:.1f} ms ({min(waits) * 1e3:.1f}-{max(waits) * 1e3:.1f})"
    )


if __name__ == "__main__":
    main()
