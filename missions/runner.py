"""`mission run`: fly one mission with the simulator and the companion as separate processes.

The runner starts ``flight-sim serve`` and ``companion run`` (``python -m flight_sim.cli`` and
``python -m companion.cli``), talking MAVLink over loopback UDP and zenoh over a loopback TCP
endpoint, and acts as the ground station:

1. connect: wait for the autopilot's (component 1) and the camera's (component 100) heartbeats;
2. arm and take off to ``control.altitude_m`` (done when the vehicle is within 1.5 m of it);
3. acquire: send MAV_CMD_CAMERA_TRACK_RECTANGLE with the target's first in-view ground-truth box
   (from the zenoh ground-truth key), as a person clicking in QGroundControl would;
4. follow for ``duration_s`` of simulated time;
5. stop tracking, land (bounded wait), stop both processes (SIGINT, then SIGTERM, SIGKILL).

Mission time is the simulator's time (lockstep ticks / frame exposure times), never the wall
clock; the wall clock (an injected :class:`~pvtpp.clock.Clock`) only bounds waits so a stuck
child fails the mission instead of hanging it. A child that exits early is reported, the
summary of what was flown is still written with ``failure`` set, and the run returns non-zero.

This module holds :func:`run_mission` and the ``run`` CLI; the parts live in
:mod:`missions.launch` (command lines, configs, process start), :mod:`missions.flight` (the state
machine), :mod:`missions.drive` (real-time loop, lockstep participant) and :mod:`missions.summary`.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml

from missions.drive import fly_lockstep, fly_realtime, mission_participant, wait_sim_lockstep
from missions.flight import Flight, FlightState
from missions.gcs import MissionError
from missions.launch import (
    FLIGHT_LOG,
    GROUND_TRUTH,
    RAW_VIDEO,
    SUMMARY,
    RunnerOptions,
    RunnerPorts,
    companion_argv,
    ephemeral_port_range,
    ports_at_risk,
    sim_argv,
    start_companion,
    start_simulator,
    udp_url,
)
from missions.procs import ChildExited, Supervisor
from missions.provenance import run_provenance
from missions.spec import MissionSpec, load_spec, spec_to_dict, validate_spec
from missions.summary import MissionResult, summarize_run, write_run_info
from pvtpp.clock import Clock, MonotonicClock
from pvtpp.config import ConfigError

__all__ = [
    "MissionResult",
    "RunnerOptions",
    "RunnerPorts",
    "add_parser",
    "add_runner_arguments",
    "companion_argv",
    "load_and_validate",
    "options_from_args",
    "run_mission",
    "sim_argv",
    "summarize_run",
]

log = logging.getLogger(__name__)

#: wall seconds each child of a lockstep run that ended well gets to end by itself before it is
#: interrupted: the simulator ends once every participant answered the last tick, the companion as
#: soon as it sees the simulator's lockstep close (its last tick done)
LOCKSTEP_END_GRACE_S = 5.0


class _Terminated(Exception):
    """SIGTERM to the runner (handled like Ctrl-C)."""


def _phase(flight: Flight | None) -> str:
    return flight.state.phase.value if flight else "start"


def _warm_report() -> threading.Thread:
    """Import the summary's plotting (matplotlib: most of the summary's time) in a thread while
    the children stop, which is all waiting here; a failure shows again in the summary's import."""

    def warm() -> None:
        try:
            import missions.report  # noqa: F401
            from pvtpp.bench.plots import pyplot

            pyplot()
        except Exception as exc:  # the summary imports them again and reports it there
            log.debug("report imports: %s", exc)

    th = threading.Thread(target=warm, name="report-imports", daemon=True)
    th.start()
    return th


def run_mission(
    spec: MissionSpec,
    out_dir: str | Path,
    opts: RunnerOptions | None = None,
    clock: Clock | None = None,
    on_started: Callable[[Supervisor], None] | None = None,
) -> MissionResult:
    """Fly ``spec``; always writes ``out_dir/summary.json``; exit code 0 only for a complete mission."""
    import zenoh

    from companion import wire
    from missions.gcs import GcsLink
    from missions.recorder import SimRecorder

    opts = opts or RunnerOptions()
    clock = clock or MonotonicClock()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for stale in (SUMMARY, FLIGHT_LOG, GROUND_TRUTH):
        (out / stale).unlink(missing_ok=True)
    (out / "mission.yaml").write_text(yaml.safe_dump(spec_to_dict(spec), sort_keys=False))
    ports = opts.ports
    ephemeral = ephemeral_port_range()
    risky = ports_at_risk(ports, ephemeral)
    if risky:
        log.warning(
            "ports %s lie in this machine's ephemeral range %d-%d: an outgoing connection may hold "
            "one when the simulator or the companion binds it (the child then fails at start with "
            "'Address already in use'); ports below %d cannot collide so",
            ", ".join(map(str, risky)),
            *ephemeral,
            ephemeral[0],
        )
    sup = Supervisor(stop_timeout_s=opts.stop_timeout_s)
    failure: dict[str, Any] | None = None
    exit_code = 0
    flight: Flight | None = None
    session = recorder = gcs = None
    try:
        gcs = GcsLink(
            udp_url(ports.gcs_port, "udpin"), udp_url(ports.camera_port, "udpin"), clock, opts.signing_key
        )
        # opened before the simulator is up: no 0.5 s wait for it (the recorder subscribes, the
        # lockstep participant waits for its match)
        session = zenoh.open(wire.zenoh_config(connect=[ports.zenoh_endpoint], wait_for_peers=False))
        recorder = SimRecorder(
            session, out / GROUND_TRUTH, video_path=out / RAW_VIDEO if opts.video else None
        )
        participant = mission_participant(session) if spec.clock == "lockstep" else None
        # both children at once: the companion's imports and model load overlap the simulator's
        # start-up; in lockstep the simulator holds tick 0 until both participants are there, and
        # the companion waits for the simulator's lockstep to come up (lockstep.start_timeout_s)
        start_simulator(sup, spec, out, opts)
        start_companion(sup, spec, out, opts)
        if participant is not None:
            wait_sim_lockstep(sup, clock, participant, opts.connect_timeout_s)
        if on_started is not None:
            on_started(sup)
        flight = Flight(spec, gcs, recorder, sup, clock, opts)
        if participant is not None:
            fly_lockstep(flight, participant, opts)
        else:
            fly_realtime(flight)
    except ChildExited as exc:
        failure = {
            "kind": "process-exited",
            "process": exc.name,
            "returncode": exc.returncode,
            "phase": _phase(flight),
        }
        if exc.last_line:
            failure["message"] = exc.last_line
        log.error(
            "%s crashed during %s: code %s\n%s", exc.name, failure["phase"], exc.returncode, exc.log_tail
        )
        exit_code = 1
    except MissionError as exc:
        failure = {"kind": "mission-error", "message": str(exc), "phase": _phase(flight)}
        log.error("mission failed: %s", exc)
        exit_code = 1
    except (KeyboardInterrupt, _Terminated):
        failure = {"kind": "interrupted", "phase": _phase(flight)}
        log.warning("interrupted: stopping the simulator and the companion")
        exit_code = 130
    finally:
        warm = _warm_report()
        # the simulator first. In a lockstep run that ended well each ends by itself, its last
        # tick done (LOCKSTEP_END_GRACE_S each before it is interrupted): the simulator once the
        # companion answered the tick our ground station ended the run at, the companion once it
        # sees the simulator's lockstep close
        ended = spec.clock == "lockstep" and failure is None
        grace = LOCKSTEP_END_GRACE_S if ended else 0.0
        stops = sup.stop_all(reverse=False, grace_s=grace, grace_first=ended)
        if recorder is not None:
            recorder.close()
        if session is not None:
            session.close()
        if gcs is not None:
            gcs.close()
    warm.join()
    state = flight.state if flight else FlightState()
    provenance = run_provenance(spec, out, opts.extra_companion_args)
    summary = summarize_run(
        spec,
        out,
        state,
        failure,
        opts.lost_min_frames,
        video_frames=recorder.video_frames if (recorder is not None and opts.video) else None,
        provenance=provenance,
        background_plots=opts.background_plots,
    )
    if exit_code == 0 and summary.get("failure"):  # flown, but failed (e.g. tracking never started)
        exit_code = 1
    write_run_info(out, ports, stops, state, gcs, recorder, exit_code, provenance)
    return MissionResult(out, summary, exit_code)


# ----- CLI -----------------------------------------------------------------------------------------
def add_runner_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("ports (choose distinct ones for parallel runs)")
    g.add_argument("--vehicle-port", type=int, default=14540, help="sim <-> companion MAVLink UDP port")
    g.add_argument("--gcs-port", type=int, default=14550, help="sim -> GCS MAVLink UDP port")
    g.add_argument("--camera-port", type=int, default=14551, help="companion camera -> GCS MAVLink UDP port")
    g.add_argument("--zenoh", default="tcp/127.0.0.1:7447", help="zenoh endpoint the sim listens on")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a spec field")
    p.add_argument(
        "--autopilot", choices=["px4", "ardupilot"], default="px4", help="the simulator's mode profile"
    )
    p.add_argument(
        "--companion-set",
        action="append",
        default=[],
        metavar="A.B=C",
        help="override a companion config key (passed to `companion run --set`)",
    )
    p.add_argument("--video", action="store_true", help="also write DIR/annotated.mp4 (GT, estimate, CLE)")
    p.add_argument(
        "--camera-while-landing",
        action="store_true",
        help="the simulator renders during the landing too (default: its camera pauses in the descent, "
        "which nothing scores; on with --video)",
    )
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink 2 signing key file (64 hex characters): the simulator, the companion and the "
        "runner's GCS sign every message and refuse unsigned ones",
    )
    p.add_argument(
        "--land-wait-s",
        type=float,
        default=60.0,
        help="at most this many simulated seconds to wait for touchdown after the land command; the wait ends at touchdown, or early when the descent cannot make it (0: do not wait; default: %(default)s)",
    )


def options_from_args(args: argparse.Namespace) -> RunnerOptions:
    return RunnerOptions(
        ports=RunnerPorts(args.vehicle_port, args.gcs_port, args.camera_port, args.zenoh),
        autopilot=args.autopilot,
        signing_key=args.signing_key,
        extra_companion_args=tuple(a for kv in args.companion_set for a in ("--set", kv)),
        video=args.video,
        camera_while_landing=args.camera_while_landing,
        wait_landed=args.land_wait_s > 0,
        land_timeout_sim_s=max(args.land_wait_s, 0.0),
    )


def load_and_validate(path: str, overrides: Sequence[str] = ()) -> MissionSpec:
    spec = load_spec(path, overrides)
    return validate_spec(spec, str(path))


def _install_sigterm() -> None:
    def handler(signum, frame):
        raise _Terminated()

    signal.signal(signal.SIGTERM, handler)


def _cmd_run(args: argparse.Namespace) -> int:
    try:
        spec = load_and_validate(args.spec, args.set)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.print_config:
        print(yaml.safe_dump(spec_to_dict(spec), sort_keys=False), end="")
        return 0
    if args.out is None:
        raise ValueError("--out is required (unless --print-config)")
    _install_sigterm()
    res = run_mission(spec, args.out, options_from_args(args))
    s = res.summary
    print(
        f"{spec.name}: cle_mean_px={s['cle_mean_px']} dp20={s['dp20']} auc={s['auc']} "
        f"-> {res.out_dir / SUMMARY}"
    )
    if res.failure:
        print(f"FAILED: {json.dumps(res.failure)}", file=sys.stderr)
    return res.exit_code


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("run", help="fly one mission (sim + companion) and write its report")
    p.add_argument("spec", help="mission YAML file")
    p.add_argument(
        "--out",
        default=None,
        help="output directory (summary.json, logs, plots); required unless --print-config",
    )
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print the resolved mission spec (--set applied) as YAML and exit",
    )
    add_runner_arguments(p)
    p.set_defaults(func=_cmd_run)
