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
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import os
import signal
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from missions.gcs import MissionError
from missions.procs import ChildExited, ManagedProcess, Supervisor
from missions.spec import MissionSpec, load_spec, spec_to_dict, validate_spec
from pvtpp.clock import Clock, MonotonicClock
from pvtpp.config import ConfigError
from pvtpp.types import Box

__all__ = [
    "MissionResult",
    "RunnerOptions",
    "RunnerPorts",
    "add_parser",
    "companion_argv",
    "run_mission",
    "sim_argv",
    "summarize_run",
]

log = logging.getLogger(__name__)

SUMMARY = "summary.json"
FLIGHT_LOG = "flight_log.jsonl"
GROUND_TRUTH = "ground_truth.jsonl"


@dataclass(frozen=True)
class RunnerPorts:
    """Where the processes meet; distinct blocks let parallel runs share one machine."""

    vehicle_port: int = 14540  # sim autopilot <-> companion vehicle link
    gcs_port: int = 14550  # sim autopilot -> runner (GCS)
    camera_port: int = 14551  # companion camera component -> runner (GCS)
    zenoh_endpoint: str = "tcp/127.0.0.1:7447"  # the sim listens, companion and runner connect

    @classmethod
    def block(cls, mavlink_base: int, zenoh_port: int) -> RunnerPorts:
        return cls(mavlink_base, mavlink_base + 1, mavlink_base + 2, f"tcp/127.0.0.1:{zenoh_port}")


@dataclass(frozen=True)
class RunnerOptions:
    ports: RunnerPorts = field(default_factory=RunnerPorts)
    python: str = sys.executable
    connect_timeout_s: float = 90.0  # wall: start-up of both processes (imports, JSBSim, torch)
    stall_timeout_s: float = 60.0  # wall: simulated time not advancing
    ack_timeout_s: float = 30.0  # wall: waiting for a COMMAND_ACK
    takeoff_timeout_sim_s: float = 60.0
    land_timeout_sim_s: float = 30.0
    stop_timeout_s: float = 10.0
    wait_landed: bool = True
    autopilot: str = "px4"
    extra_sim_args: tuple[str, ...] = ()
    extra_companion_args: tuple[str, ...] = ()
    lost_min_frames: int = 5
    #: the modules run as ``python -m MODULE``; tests substitute small stand-ins
    sim_module: str = "flight_sim.cli"
    companion_module: str = "companion.cli"


@dataclass
class MissionResult:
    out_dir: Path
    summary: dict[str, Any]
    exit_code: int

    @property
    def failure(self) -> dict[str, Any] | None:
        return self.summary.get("failure")


# ----- child command lines -----------------------------------------------------------------------
def _udp(port: int, direction: str) -> str:
    return f"{direction}:127.0.0.1:{port}"


def sim_argv(spec: MissionSpec, ports: RunnerPorts, out_dir: Path, opts: RunnerOptions) -> list[str]:
    argv = [
        opts.python,
        "-m",
        opts.sim_module,
        "serve",
        "--scenario",
        spec.scenario,
        "--seed",
        str(spec.seed),
        "--lockstep" if spec.clock == "lockstep" else "--realtime",
        "--mavlink",
        _udp(ports.vehicle_port, "udpout"),
        "--mavlink",
        _udp(ports.gcs_port, "udpout"),
        "--autopilot",
        opts.autopilot,
        "--zenoh-listen",
        ports.zenoh_endpoint,
    ]
    if spec.clock == "lockstep":
        argv += ["--lockstep-participant", "companion"]
    if spec.target.path is not None:
        override = out_dir / "scenario_override.json"
        override.write_text(json.dumps({"target": {"path": spec.target.path}}, indent=2))
        argv += ["--scenario-override", str(override)]
    return argv + list(opts.extra_sim_args)


def companion_config(spec: MissionSpec, out_dir: Path) -> dict[str, Any]:
    """The companion's YAML config for this mission (tracker, predictor, latency, control, log)."""
    lat = spec.latency_spec
    cfg: dict[str, Any] = {
        "seed": spec.seed,
        "tracker": {"name": spec.tracker.name},
        "predictor": {"name": spec.predictor.name},
        "latency": {"profile": lat.profile} if lat.profile is not None else {"fixed_ms": lat.fixed_ms},
        "control": {"standoff_m": spec.control.standoff_m, "altitude_m": spec.control.altitude_m},
        "log": {"path": str(out_dir / FLIGHT_LOG)},
    }
    if spec.tracker.checkpoint is not None:
        cfg["tracker"]["checkpoint"] = str(spec.tracker.checkpoint)
    if spec.predictor.checkpoint is not None:
        cfg["predictor"]["checkpoint"] = str(spec.predictor.checkpoint)
    return cfg


def companion_argv(spec: MissionSpec, ports: RunnerPorts, out_dir: Path, opts: RunnerOptions) -> list[str]:
    cfg_path = out_dir / "companion.yaml"
    cfg_path.write_text(yaml.safe_dump(companion_config(spec, out_dir), sort_keys=False))
    argv = [
        opts.python,
        "-m",
        opts.companion_module,
        "run",
        "--config",
        str(cfg_path),
        "--vehicle",
        _udp(ports.vehicle_port, "udpin"),
        "--camera",
        f"zenoh://{ports.zenoh_endpoint}",
        "--gcs",
        _udp(ports.camera_port, "udpout"),
    ]
    if spec.clock == "lockstep":
        argv.append("--lockstep")
    return argv + list(opts.extra_companion_args)


# ----- the flight --------------------------------------------------------------------------------
@dataclass
class FlightState:
    phase: str = "start"
    acquisition_frame: int | None = None
    acquisition_box: Box | None = None
    acquisition_t_s: float | None = None
    follow_end_t_s: float | None = None
    last_frame: int | None = None
    landed: bool | None = None
    phase_times: list[tuple[str, float]] = field(default_factory=list)

    def enter(self, phase: str, t_s: float) -> None:
        log.info("phase %s at sim t=%.3f s", phase, t_s)
        self.phase = phase
        self.phase_times.append((phase, t_s))


class Flight:
    """The GCS's state machine, stepped by the runner loop."""

    def __init__(self, spec: MissionSpec, gcs, recorder, sup: Supervisor, clock: Clock, opts: RunnerOptions):
        self.spec = spec
        self.gcs = gcs
        self.rec = recorder
        self.sup = sup
        self.clock = clock
        self.opts = opts
        self.state = FlightState()
        self._t0_wall = clock.now_s()
        self._last_progress = (-math.inf, clock.now_s())
        self._ack_wait: tuple[str, int, int, int, float] | None = None

    def _wall(self) -> float:
        return self.clock.now_s()

    def _check_stall(self, sim_t: float) -> None:
        last_sim, last_wall = self._last_progress
        if sim_t > last_sim:
            self._last_progress = (sim_t, self._wall())
        elif self._wall() - last_wall > self.opts.stall_timeout_s:
            raise MissionError(
                f"simulated time stuck at {sim_t:.3f} s for {self.opts.stall_timeout_s:.0f} s (phase {self.state.phase})"
            )

    def _expect_ack(self, what: str, command: int, comp: int, since: int) -> None:
        self._ack_wait = (what, command, comp, since, self._wall())

    def _ack_ok(self, allow_fail: bool = False) -> bool:
        """True once the awaited ACK arrived (raises if refused, unless allowed)."""
        if self._ack_wait is None:
            return True
        what, command, comp, since, t_sent = self._ack_wait
        ack = self.gcs.ack_for(command, comp, since)
        if ack is None:
            if self._wall() - t_sent > self.opts.ack_timeout_s:
                raise MissionError(f"{what}: no COMMAND_ACK within {self.opts.ack_timeout_s:.0f} s")
            return False
        self._ack_wait = None
        if not ack.accepted and not allow_fail:
            texts = "; ".join(self.gcs.state.statustexts[-3:])
            raise MissionError(f"{what} refused (MAV_RESULT {ack.result}). {texts}")
        return True

    def step(self) -> bool:
        """Advance the mission; False when it is over."""
        from missions.gcs import (
            AUTOPILOT_COMPID,
            CAMERA_COMPID,
            MAV_CMD_CAMERA_TRACK_RECTANGLE,
            MAV_CMD_COMPONENT_ARM_DISARM,
            MAV_CMD_NAV_TAKEOFF,
        )

        self.gcs.poll()
        self.sup.check()
        st = self.state
        sim_t = self.rec.sim_time_s()
        truth, header, _ = self.rec.snapshot()
        if truth is not None:
            st.last_frame = truth.frame_index
        if st.phase == "start":
            st.enter("connect", sim_t)
        if st.phase == "connect":
            if self.gcs.have_autopilot() and self.gcs.have_camera() and truth is not None:
                since = self.gcs.arm()
                self._expect_ack("arm", MAV_CMD_COMPONENT_ARM_DISARM, AUTOPILOT_COMPID, since)
                st.enter("arm", sim_t)
            elif self._wall() - self._t0_wall > self.opts.connect_timeout_s:
                missing = [
                    n
                    for n, ok in (
                        ("autopilot heartbeat", self.gcs.have_autopilot()),
                        ("camera heartbeat", self.gcs.have_camera()),
                        ("ground truth on zenoh", truth is not None),
                    )
                    if not ok
                ]
                raise MissionError(
                    f"connect: no {', '.join(missing)} within {self.opts.connect_timeout_s:.0f} s"
                )
            return True
        self._check_stall(sim_t)
        if st.phase == "arm":
            if self._ack_ok():
                since = self.gcs.takeoff(self.spec.control.altitude_m)
                self._expect_ack("takeoff", MAV_CMD_NAV_TAKEOFF, AUTOPILOT_COMPID, since)
                st.enter("takeoff", sim_t)
        elif st.phase == "takeoff":
            # an autopilot already in the air may refuse a takeoff: the altitude decides
            self._ack_ok(allow_fail=True)
            alt = self._altitude_m(header)
            if alt is not None and alt >= self.spec.control.altitude_m - 1.5:
                st.enter("acquire", sim_t)
            elif sim_t - st.phase_times[-1][1] > self.opts.takeoff_timeout_sim_s:
                raise MissionError(
                    f"takeoff: altitude {alt} m after {self.opts.takeoff_timeout_sim_s:.0f} s (wanted {self.spec.control.altitude_m} m)"
                )
        elif st.phase == "acquire":
            if (
                truth is not None
                and truth.in_view
                and truth.box is not None
                and truth.image_wh_px is not None
            ):
                w, h = truth.image_wh_px
                b = truth.box.clipped(w, h)
                if b.w_px >= 2.0 and b.h_px >= 2.0:
                    x1, y1, x2, y2 = b.to_corners()
                    self.gcs.request_tracking_status()
                    since = self.gcs.track_rectangle(x1 / w, y1 / h, x2 / w, y2 / h)
                    self._expect_ack("TRACK_RECTANGLE", MAV_CMD_CAMERA_TRACK_RECTANGLE, CAMERA_COMPID, since)
                    st.acquisition_frame = truth.frame_index
                    st.acquisition_box = b
                    st.acquisition_t_s = truth.t_s
                    st.follow_end_t_s = truth.t_s + self.spec.duration_s
                    st.enter("follow", sim_t)
        elif st.phase == "follow":
            self._ack_ok()
            assert st.follow_end_t_s is not None
            if truth is not None and truth.t_s >= st.follow_end_t_s:
                self.gcs.stop_tracking()
                since = self.gcs.land()
                from missions.gcs import MAV_CMD_NAV_LAND

                self._expect_ack("land", MAV_CMD_NAV_LAND, AUTOPILOT_COMPID, since)
                st.enter("land", sim_t)
                if not self.opts.wait_landed:
                    st.landed = None
                    return False
        elif st.phase == "land":
            self._ack_ok(allow_fail=True)
            alt = self._altitude_m(header)
            if alt is not None and alt < 0.5:
                st.landed = True
                st.enter("landed", sim_t)
                return False
            if sim_t - st.phase_times[-1][1] > self.opts.land_timeout_sim_s:
                st.landed = False
                log.warning(
                    "not landed %.0f s after the land command (altitude %s m)",
                    self.opts.land_timeout_sim_s,
                    alt,
                )
                return False
        return True

    def _altitude_m(self, header) -> float | None:
        if header is not None:
            return -float(header.vehicle_down_m)
        pos = self.gcs.state.local_position_ned_m
        return None if pos is None else -pos[2]


# ----- summaries -----------------------------------------------------------------------------------
def summarize_run(
    spec: MissionSpec,
    out_dir: Path,
    state: FlightState,
    failure: dict[str, Any] | None,
    lost_min_frames: int = 5,
) -> dict[str, Any]:
    """Read the run's files back, compute the metrics, write summary.json and the plots."""
    from missions.records import read_flight_log, read_truth
    from missions.report import compute_summary, plot_cle, plot_trajectories, write_json

    problems: list[str] = []
    truth_path = out_dir / GROUND_TRUTH
    log_path = out_dir / FLIGHT_LOG
    truth = read_truth(truth_path, problems) if truth_path.exists() else []
    if log_path.exists():
        records = read_flight_log(log_path, problems)
    else:
        records = []
        problems.append(f"{log_path}: no flight log was written")
    eval_frames = None
    if state.acquisition_frame is not None:
        end_t = state.follow_end_t_s if state.follow_end_t_s is not None else math.inf
        last = [t.frame_index for t in truth if t.frame_index >= state.acquisition_frame and t.t_s <= end_t]
        if last:
            eval_frames = (state.acquisition_frame, max(last))
    meta = {
        "mission": spec.name,
        "scenario": spec.scenario,
        "seed": spec.seed,
        "clock": spec.clock,
        "duration_s": spec.duration_s,
        "tracker": spec.tracker.name,
        "predictor": spec.predictor.name,
        "latency": spec.latency_spec.label,
        "acquisition": None
        if state.acquisition_box is None
        else {"frame_index": state.acquisition_frame, "box_xywh": list(state.acquisition_box.to_xywh())},
        "landed": state.landed,
        "failure": failure,
        "problems": problems,
    }
    summary, pairs = compute_summary(
        truth,
        records,
        init_box=state.acquisition_box,
        eval_frames=eval_frames,
        standoff_m=spec.control.standoff_m,
        lost_min_frames=lost_min_frames,
        meta=meta,
    )
    write_json(out_dir / SUMMARY, summary)
    title = f"{spec.name}: {spec.predictor.name} @ {spec.latency_spec.label}"
    if pairs:
        plot_cle(pairs, out_dir / "cle.png", title)
    if truth:
        plot_trajectories(truth, out_dir / "trajectory.png", title)
    return summary


class _Terminated(Exception):
    """SIGTERM to the runner (handled like Ctrl-C)."""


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
    env = {**os.environ, "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"}
    sup = Supervisor(stop_timeout_s=opts.stop_timeout_s)
    failure: dict[str, Any] | None = None
    exit_code = 0
    flight: Flight | None = None
    session = recorder = gcs = None
    try:
        gcs = GcsLink(_udp(ports.gcs_port, "udpin"), _udp(ports.camera_port, "udpin"), clock)
        session = zenoh.open(wire.zenoh_config(connect=[ports.zenoh_endpoint]))
        recorder = SimRecorder(session, out / GROUND_TRUTH)
        sup.start(
            ManagedProcess("flight-sim", sim_argv(spec, ports, out, opts), out / "flight_sim.log", env=env)
        )
        sup.start(
            ManagedProcess(
                "companion", companion_argv(spec, ports, out, opts), out / "companion.log", env=env
            )
        )
        if on_started is not None:
            on_started(sup)
        flight = Flight(spec, gcs, recorder, sup, clock, opts)
        while flight.step():
            clock.wait_until(clock.now_s() + 0.002)
    except ChildExited as exc:
        failure = {
            "kind": "process-exited",
            "process": exc.name,
            "returncode": exc.returncode,
            "phase": flight.state.phase if flight else "start",
        }
        log.error(
            "%s crashed during %s: code %s\n%s", exc.name, failure["phase"], exc.returncode, exc.log_tail
        )
        exit_code = 1
    except MissionError as exc:
        failure = {
            "kind": "mission-error",
            "message": str(exc),
            "phase": flight.state.phase if flight else "start",
        }
        log.error("mission failed: %s", exc)
        exit_code = 1
    except (KeyboardInterrupt, _Terminated):
        failure = {"kind": "interrupted", "phase": flight.state.phase if flight else "start"}
        log.warning("interrupted: stopping the simulator and the companion")
        exit_code = 130
    finally:
        stops = sup.stop_all()
        if recorder is not None:
            recorder.close()
        if session is not None:
            session.close()
        if gcs is not None:
            gcs.close()
    state = flight.state if flight else FlightState()
    summary = summarize_run(spec, out, state, failure, opts.lost_min_frames)
    run_info = {
        "ports": dataclasses.asdict(ports),
        "processes": [dataclasses.asdict(s) for s in stops],
        "phases": [{"phase": p, "sim_t_s": t} for p, t in state.phase_times],
        "camera_status_counts": {} if gcs is None else gcs.state.camera_status_counts,
        "acks": [] if gcs is None else [dataclasses.asdict(a) for a in gcs.state.acks],
        "statustexts": [] if gcs is None else gcs.state.statustexts,
        "recorder_errors": [] if recorder is None else recorder.errors,
        "exit_code": exit_code,
    }
    from missions.report import write_json

    write_json(out / "run.json", run_info)
    return MissionResult(out, summary, exit_code)


# ----- CLI -----------------------------------------------------------------------------------------
def add_runner_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("ports (choose distinct ones for parallel runs)")
    g.add_argument("--vehicle-port", type=int, default=14540, help="sim <-> companion MAVLink UDP port")
    g.add_argument("--gcs-port", type=int, default=14550, help="sim -> GCS MAVLink UDP port")
    g.add_argument("--camera-port", type=int, default=14551, help="companion camera -> GCS MAVLink UDP port")
    g.add_argument("--zenoh", default="tcp/127.0.0.1:7447", help="zenoh endpoint the sim listens on")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a spec field")
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    p.add_argument("--no-wait-landed", action="store_true", help="stop after the land command is sent")


def options_from_args(args: argparse.Namespace) -> RunnerOptions:
    return RunnerOptions(
        ports=RunnerPorts(args.vehicle_port, args.gcs_port, args.camera_port, args.zenoh),
        autopilot=args.autopilot,
        wait_landed=not args.no_wait_landed,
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
    p.add_argument("--out", required=True, help="output directory (summary.json, logs, plots)")
    add_runner_arguments(p)
    p.set_defaults(func=_cmd_run)
