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

from companion.mavlink_ids import (
    COMPONENT_CAMERA,
    COMPONENT_ONBOARD_COMPUTER,
    MAV_RESULT_TEMPORARILY_REJECTED,
)
from missions.gcs import GCS_COMPID, GCS_SYSID, MissionError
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

COMPANION_SYSID = 1

SUMMARY = "summary.json"
RAW_VIDEO = "camera_raw.mp4"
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
    acquire_timeout_sim_s: float = 30.0
    camera_sync_timeout_s: float = 2.0  # wall: waiting for the companion's camera heartbeat (lockstep)
    stop_timeout_s: float = 10.0
    wait_landed: bool = True
    autopilot: str = "px4"
    extra_sim_args: tuple[str, ...] = ()
    extra_companion_args: tuple[str, ...] = ()
    lost_min_frames: int = 5
    #: the modules run as ``python -m MODULE``; tests substitute small stand-ins
    #: record the camera stream and write DIR/annotated.mp4 (ground truth, estimate, CLE)
    video: bool = False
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
        argv += [
            "--control-hz",
            "50",
            "--lockstep-participant",
            f"companion={COMPANION_SYSID}:{COMPONENT_ONBOARD_COMPUTER}",
            "--lockstep-participant",
            f"mission={GCS_SYSID}:{GCS_COMPID}",
        ]
    if spec.target.path is not None:
        override = out_dir / "scenario_override.json"
        override.write_text(json.dumps({"target": {"path": spec.target.path}}, indent=2))
        # the override goes through missions.sim_entry, which registers the changed scenario
        i = argv.index(opts.sim_module)
        argv[i : i + 1] = [
            "missions.sim_entry",
            "--scenario-override",
            str(override),
            "--module",
            opts.sim_module,
        ]
    return argv + list(opts.extra_sim_args)


def companion_config(spec: MissionSpec, ports: RunnerPorts, out_dir: Path) -> dict[str, Any]:
    """The companion's YAML config (``companion.app.CompanionConfig``) for this mission."""
    lat = spec.latency_spec
    latency = lat.profile if lat.profile is not None else f"{lat.fixed_ms:g}ms"
    host, _, port = ports.zenoh_endpoint.removeprefix("tcp/").rpartition(":")
    tracking: dict[str, Any] = {
        "tracker": spec.tracker.name,
        "predictor": spec.predictor.name,
        "latency": latency,
        "seed": spec.seed,
    }
    if spec.tracker.checkpoint is not None:
        tracking["tracker_checkpoint"] = str(spec.tracker.checkpoint)
    if spec.predictor.checkpoint is not None:
        tracking["predictor_checkpoint"] = str(spec.predictor.checkpoint)
    extra: dict[str, Any] = {}
    if spec.control.geofence_radius_m is not None:
        extra["safety"] = {"limits": {"geofence_radius_m": spec.control.geofence_radius_m}}
    return {
        **extra,
        "vehicle": {"url": _udp(ports.vehicle_port, "udpin")},
        "camera": {"url": f"zenoh://{host}:{port}"},
        "gcs": {"url": _udp(ports.camera_port, "udpout")},
        "tracking": tracking,
        "control": {"follow": {"standoff_m": spec.control.standoff_m}},
        "log": {"path": str(out_dir / FLIGHT_LOG)},
        # short: after the simulator stops, the companion notices within this many wall seconds
        "lockstep": {"enabled": spec.clock == "lockstep", "timeout_s": 5.0},
    }


def check_companion_config(cfg: dict[str, Any], source: str) -> None:
    """Type-check the config with the companion's own dataclasses, when it is installed."""
    try:
        from companion.app import CompanionConfig
    except ImportError:
        log.warning("companion is not installed: its config is not checked before the start")
        return
    from pvtpp.config import from_dict

    from_dict(CompanionConfig, cfg, source=source)


def companion_argv(spec: MissionSpec, ports: RunnerPorts, out_dir: Path, opts: RunnerOptions) -> list[str]:
    cfg_path = out_dir / "companion.yaml"
    cfg = companion_config(spec, ports, out_dir)
    check_companion_config(cfg, str(cfg_path))
    cfg_path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    argv = [opts.python, "-m", opts.companion_module, "run", "--config", str(cfg_path)]
    if spec.clock == "lockstep":
        argv.append("--lockstep")
    return argv + list(opts.extra_companion_args)


def _altitude(truth) -> float | None:
    if truth is None or truth.vehicle_ned_m is None:
        return None
    return -truth.vehicle_ned_m[2]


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
    airborne_start: bool = False
    sync_fallbacks: int = 0  # lockstep camera commands sent without the companion's heartbeat
    phase_times: list[tuple[str, float]] = field(default_factory=list)

    def enter(self, phase: str, t_s: float) -> None:
        log.info("phase %s at sim t=%.3f s", phase, t_s)
        self.phase = phase
        self.phase_times.append((phase, t_s))


@dataclass
class _AckWait:
    what: str
    command: int
    comp: int
    since: int
    tick: int | None  # lockstep: the tick it was sent at
    t_wall_s: float
    allow_fail: bool = False
    # camera commands: what to queue again after a TEMPORARILY_REJECTED (e.g. no video frame yet)
    resend: _CameraCommand | None = None


@dataclass(frozen=True)
class _CameraCommand:
    """A queued camera command: ``send()`` puts it on the wire and returns the ACK search start
    (None: cannot go out yet); ``tries`` counts the sends after temporary rejections."""

    what: str
    send: Callable[[], int | None]
    command: int
    allow_fail: bool = False
    tries: int = 1


CAMERA_RETRIES = 5


class Flight:
    """The GCS's state machine: one :meth:`step` per lockstep tick (or per loop pass in real time).

    In lockstep every decision depends only on what the simulator sent for ticks up to the current
    one, so two runs make the same decisions at the same ticks:

    * commands to the autopilot are sent while the simulator waits for this runner's ``done`` and
      are applied by it at the next tick;
    * commands to the camera are sent at whole simulated seconds, after the companion's camera
      heartbeat of that tick arrived (it is sent at the end of the companion's step), so the
      companion handles them at the next tick;
    * an ACK is looked at two ticks after its command, when it has certainly arrived.
    """

    def __init__(self, spec: MissionSpec, gcs, recorder, sup: Supervisor, clock: Clock, opts: RunnerOptions):
        self.spec = spec
        self.gcs = gcs
        self.rec = recorder
        self.sup = sup
        self.clock = clock
        self.opts = opts
        self.lockstep = spec.clock == "lockstep"
        self.state = FlightState()
        self._t0_wall = clock.now_s()
        self._acks: list[_AckWait] = []
        self._camera_queue: list[_CameraCommand] = []
        self.tick_index: int | None = None
        self.t_s = -math.inf
        self._t_ns: int | None = None

    def _wall(self) -> float:
        return self.clock.now_s()

    # ----- acknowledgements -----------------------------------------------------------------------
    def _expect_ack(self, what: str, command: int, comp: int, since: int, allow_fail: bool = False) -> None:
        self._acks.append(_AckWait(what, command, comp, since, self.tick_index, self._wall(), allow_fail))

    def _check_acks(self) -> None:
        """Raise for a refused command; in lockstep a missing ACK two ticks later is an error too."""
        keep = []
        for w in self._acks:
            early = self.lockstep and w.tick is not None and self.tick_index is not None
            if early and self.tick_index < w.tick + 2:
                keep.append(w)
                continue
            ack = self.gcs.ack_for(w.command, w.comp, w.since)
            if ack is None:
                if self._wall() - w.t_wall_s > self.opts.ack_timeout_s:
                    raise MissionError(f"{w.what}: no COMMAND_ACK within {self.opts.ack_timeout_s:.0f} s")
                keep.append(w)
                continue
            retry = ack.result == MAV_RESULT_TEMPORARILY_REJECTED and w.resend is not None
            if retry and w.resend.tries < CAMERA_RETRIES:
                texts = "; ".join(self.gcs.state.statustexts[-1:])
                log.warning(
                    "%s temporarily rejected (try %d of %d), sending again: %s",
                    w.what,
                    w.resend.tries,
                    CAMERA_RETRIES,
                    texts,
                )
                self._camera_queue.insert(0, dataclasses.replace(w.resend, tries=w.resend.tries + 1))
                continue
            if not ack.accepted and not w.allow_fail:
                texts = "; ".join(self.gcs.state.statustexts[-3:])
                raise MissionError(f"{w.what} refused (MAV_RESULT {ack.result}). {texts}")
        self._acks = keep

    def _acked(self, command: int) -> bool:
        return not any(w.command == command for w in self._acks)

    # ----- camera commands -----------------------------------------------------------------------------
    def _camera(
        self, what: str, send: Callable[[], int | None], command: int, allow_fail: bool = False
    ) -> None:
        self._camera_queue.append(_CameraCommand(what, send, command, allow_fail))

    def camera_sync_due(self, t_ns: int) -> bool:
        """Lockstep: camera commands go out at whole simulated seconds (see the class docstring)."""
        return bool(self._camera_queue) and t_ns % 1_000_000_000 == 0 and t_ns > 0

    def flush_camera(self) -> None:
        """Send the queued camera commands in order; one that cannot go out yet stops the flush."""

        while self._camera_queue:
            cmd = self._camera_queue[0]
            since = cmd.send()
            if since is None:
                return
            self._camera_queue.pop(0)
            self._expect_ack(cmd.what, cmd.command, COMPONENT_CAMERA, since, cmd.allow_fail)
            self._acks[-1].resend = cmd

    @staticmethod
    def _acquisition_box(truth) -> Box | None:
        if truth is None or not truth.in_view or truth.box is None or truth.image_wh_px is None:
            return None
        b = truth.box.clipped(*truth.image_wh_px)
        return b if b.w_px >= 2.0 and b.h_px >= 2.0 else None

    def _send_track_rectangle(self) -> int | None:
        """TRACK_RECTANGLE with the newest in-view ground-truth box (None: not in view now, retry)."""
        truth = self._truth()
        b = self._acquisition_box(truth)
        if b is None:
            return None
        w, h = truth.image_wh_px
        x1, y1, x2, y2 = b.to_corners()
        since = self.gcs.track_rectangle(x1 / w, y1 / h, x2 / w, y2 / h)
        st = self.state
        st.acquisition_frame = truth.frame_index
        st.acquisition_box = b
        st.acquisition_t_s = truth.t_s
        log.info("TRACK_RECTANGLE sent for frame %d: %s", truth.frame_index, b.to_xywh())
        return since

    # ----- the state machine ---------------------------------------------------------------------------
    def _truth(self):
        """The newest frame the decisions may use (lockstep: exposed by the current tick)."""
        if self._t_ns is not None:
            return self.rec.truth_at(self._t_ns)
        return self.rec.snapshot()[0]

    def step(self, t_s: float, tick_index: int | None = None, t_ns: int | None = None) -> bool:
        """Advance the mission at simulated time ``t_s``; False when it is over."""
        from missions import gcs as g

        self.tick_index = tick_index
        self.t_s = t_s
        self._t_ns = t_ns
        self.sup.check()
        self._check_acks()
        st = self.state
        truth = self._truth()
        if truth is not None:
            st.last_frame = truth.frame_index
        if st.phase == "start":
            st.enter("connect", t_s)
        if st.phase == "connect":
            cam_ok = self.gcs.have_camera() and (not self.lockstep or (tick_index or 0) >= 1)
            if self.gcs.have_autopilot() and cam_ok and truth is not None and truth.vehicle_ned_m is not None:
                alt = -truth.vehicle_ned_m[2]
                if alt >= self.spec.control.altitude_m - 1.5 or alt > 2.0:
                    # the scenario starts in the air: nothing to arm or take off (autopilots refuse
                    # to arm in flight); the companion holds its own altitude band from here
                    st.airborne_start = True
                    st.enter("acquire", t_s)
                else:
                    since = self.gcs.arm()
                    self._expect_ack("arm", g.MAV_CMD_COMPONENT_ARM_DISARM, g.AUTOPILOT_COMPID, since)
                    st.enter("arm", t_s)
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
        if st.phase == "arm":
            if self._acked(g.MAV_CMD_COMPONENT_ARM_DISARM):
                since = self.gcs.takeoff(self.spec.control.altitude_m)
                self._expect_ack("takeoff", g.MAV_CMD_NAV_TAKEOFF, g.AUTOPILOT_COMPID, since)
                st.enter("takeoff", t_s)
        elif st.phase == "takeoff":
            alt = _altitude(truth)
            if alt is not None and alt >= self.spec.control.altitude_m - 1.5:
                st.enter("acquire", t_s)
            elif t_s - st.phase_times[-1][1] > self.opts.takeoff_timeout_sim_s:
                raise MissionError(
                    f"takeoff: altitude {alt} m after {self.opts.takeoff_timeout_sim_s:.0f} s "
                    f"(wanted {self.spec.control.altitude_m} m)"
                )
        elif st.phase == "acquire":
            if t_s - st.phase_times[-1][1] > self.opts.acquire_timeout_sim_s:
                raise MissionError(
                    f"acquire: the target was not in view for {self.opts.acquire_timeout_sim_s:.0f} s"
                )
            if self._acquisition_box(truth) is not None:
                # the box is taken from the newest ground truth when the command actually goes out
                self._camera(
                    "tracking-status interval",
                    self.gcs.request_tracking_status,
                    g.MAV_CMD_SET_MESSAGE_INTERVAL,
                )
                self._camera("TRACK_RECTANGLE", self._send_track_rectangle, g.MAV_CMD_CAMERA_TRACK_RECTANGLE)
                st.enter("acquiring", t_s)
        elif st.phase == "acquiring":
            if (
                st.acquisition_t_s is not None
                and not self._camera_queue
                and self._acked(g.MAV_CMD_CAMERA_TRACK_RECTANGLE)
            ):
                # sent and accepted (a temporary rejection sends it again with a newer box): the
                # follow phase starts with the frame whose box was sent
                st.follow_end_t_s = st.acquisition_t_s + self.spec.duration_s
                st.enter("follow", t_s)
        elif st.phase == "follow":
            assert st.follow_end_t_s is not None
            if truth is not None and truth.t_s >= st.follow_end_t_s:
                self._camera("STOP_TRACKING", self.gcs.stop_tracking, g.MAV_CMD_CAMERA_STOP_TRACKING)
                since = self.gcs.land()
                self._expect_ack("land", g.MAV_CMD_NAV_LAND, g.AUTOPILOT_COMPID, since, allow_fail=True)
                st.enter("land", t_s)
        elif st.phase == "land":
            alt = _altitude(truth)
            if alt is not None and alt < 0.5:
                st.landed = True
                st.enter("landed", t_s)
                return False
            if not self.opts.wait_landed or t_s - st.phase_times[-1][1] > self.opts.land_timeout_sim_s:
                if self.opts.wait_landed:
                    log.warning(
                        "not landed %.0f s after the land command (altitude %s m)",
                        self.opts.land_timeout_sim_s,
                        alt,
                    )
                st.landed = False if self.opts.wait_landed else None
                return bool(self._camera_queue)  # stop tracking still to go out
        return True


# ----- summaries -----------------------------------------------------------------------------------
def summarize_run(
    spec: MissionSpec,
    out_dir: Path,
    state: FlightState,
    failure: dict[str, Any] | None,
    lost_min_frames: int = 5,
    video_frames: Sequence[int] | None = None,
) -> dict[str, Any]:
    """Read the run's files back, compute the metrics, write summary.json and the plots."""
    from missions.records import read_flight, read_truth
    from missions.report import compute_summary, plot_cle, plot_trajectories, write_json

    problems: list[str] = []
    truth_path = out_dir / GROUND_TRUTH
    log_path = out_dir / FLIGHT_LOG
    truth = read_truth(truth_path, problems) if truth_path.exists() else []
    if log_path.exists():
        records, forecasts = read_flight(log_path, problems)
    else:
        records, forecasts = [], []
        problems.append(f"{log_path}: no flight log was written")
    eval_frames = None
    if state.acquisition_frame is not None:
        end_t = state.follow_end_t_s if state.follow_end_t_s is not None else math.inf
        last = [t.frame_index for t in truth if t.frame_index >= state.acquisition_frame and t.t_s <= end_t]
        if last:
            eval_frames = (state.acquisition_frame, max(last))
    # paths inside the run directory are given relative to it, so summaries of two runs compare equal
    problems = [p.replace(f"{out_dir}/", "") for p in problems]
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
        # > 0: a camera command went out without the lockstep sync, the run may not repeat exactly
        "lockstep_sync_fallbacks": state.sync_fallbacks,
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
        forecasts=forecasts,
    )
    write_json(out_dir / SUMMARY, summary)
    title = f"{spec.name}: {spec.predictor.name} @ {spec.latency_spec.label}"
    if pairs:
        plot_cle(pairs, out_dir / "cle.png", title)
    if truth:
        plot_trajectories(truth, out_dir / "trajectory.png", title)
    raw = out_dir / RAW_VIDEO
    if video_frames and raw.exists():
        from missions.report import annotate_video

        annotate_video(raw, video_frames, pairs, out_dir / "annotated.mp4")
        raw.unlink()
    return summary


_MISSION_PARTICIPANT = "mission"
_MISSION_PARTICIPANT_ID = 2


def _fly_realtime(flight: Flight) -> None:
    clock = flight.clock
    while True:
        flight.gcs.poll()
        if not flight.step(flight.rec.sim_time_s()):
            break
        flight.flush_camera()
        clock.wait_until(clock.now_s() + 0.002)
    flight.flush_camera()


def _wait_supervised(
    sup: Supervisor,
    clock: Clock,
    what: str,
    predicate: Callable[[], bool],
    timeout_s: float,
    phase: str = "start",
) -> None:
    """Wall-bounded wait that keeps checking the children (supervision only, not mission time)."""
    t_end = clock.now_s() + timeout_s
    while not predicate():
        sup.check()
        if clock.now_s() > t_end:
            raise MissionError(f"{what} (waited {timeout_s:.0f} s, phase {phase})")
        clock.wait_until(clock.now_s() + 0.0005)


def _wait_quietly(flight: Flight, predicate: Callable[[], bool], timeout_s: float) -> bool:
    """Like :func:`_wait`, but returns False on timeout instead of failing the mission."""
    clock = flight.clock
    t_end = clock.now_s() + timeout_s
    while not predicate():
        flight.sup.check()
        if clock.now_s() > t_end:
            return False
        clock.wait_until(clock.now_s() + 0.0005)
    return True


def _wait(flight: Flight, what: str, predicate: Callable[[], bool], timeout_s: float) -> None:
    _wait_supervised(flight.sup, flight.clock, what, predicate, timeout_s, flight.state.phase)


def _fly_lockstep(flight: Flight, session: Any, pub: Any, opts: RunnerOptions) -> None:
    """Take part in the simulator's lockstep as participant ``mission`` (see :class:`Flight`)."""
    import queue

    from companion import wire

    k = wire.keys()
    gcs = flight.gcs
    gcs.auto_heartbeat = False
    # the simulator starts ticking as soon as anyone listens to the tick key, and the companion
    # must hear tick 0: so listen only once the simulator has started, which its first frame's
    # ground truth (published before tick 0) shows
    _wait(
        flight,
        "the simulator did not start (no ground truth on zenoh)",
        lambda: (gcs.poll() or True) and flight.rec.n_ground_truth > 0,
        opts.connect_timeout_s,
    )
    ticks: queue.Queue[bytes] = queue.Queue()
    sub = session.declare_subscriber(k.tick, lambda sample: ticks.put(sample.payload.to_bytes()))
    try:
        # tick 0 may have gone out before we listened; nothing is ever sent at tick 0, so answer it now
        pub.put(wire.LockstepDone(0, 0, _MISSION_PARTICIPANT_ID).pack())
        prev_ns: int | None = None
        last_wall = flight.clock.now_s()
        while True:
            try:
                payload = ticks.get(timeout=0.05)
            except queue.Empty:
                flight.sup.check()
                if flight.clock.now_s() - last_wall > opts.stall_timeout_s:
                    raise MissionError(
                        f"no lockstep tick for {opts.stall_timeout_s:.0f} s (phase {flight.state.phase})"
                    ) from None
                continue
            last_wall = flight.clock.now_s()
            tick = wire.LockstepTick.unpack(payload)
            flight.rec.note_tick(tick.tick_index, tick.t_ns)
            if tick.tick_index == 0:
                prev_ns = tick.t_ns
                continue
            if prev_ns is not None and tick.frames_in_tick:
                lo = prev_ns

                def frames_in(lo=lo, tick=tick) -> bool:
                    return flight.rec.count_frames(lo, tick.t_ns) >= tick.frames_in_tick

                _wait(
                    flight, f"tick {tick.tick_index}: ground truth missing", frames_in, opts.stall_timeout_s
                )
            prev_ns = tick.t_ns
            gcs.poll()
            going = flight.step(tick.t_ns / 1e9, tick.tick_index, tick.t_ns)
            if tick.t_ns % 1_000_000_000 == 0:
                if flight.camera_sync_due(tick.t_ns):
                    # the companion's camera heartbeat for this whole second ends its step: after it,
                    # anything we send is handled at its next tick
                    want = tick.t_ns // 1_000_000_000 + 1

                    def heartbeat_in(want=want) -> bool:
                        gcs.poll()
                        return gcs.camera_heartbeats >= want

                    if not _wait_quietly(flight, heartbeat_in, opts.camera_sync_timeout_s):
                        # the companion's clock runs on our ticks, so its heartbeat should be here;
                        # go on rather than stall the run (the companion gives up after its own
                        # lockstep timeout), and say that this run may not repeat exactly
                        flight.state.sync_fallbacks += 1
                        log.warning(
                            "tick %d: no camera heartbeat for t=%d s within %.1f s (have %d); sending anyway",
                            tick.tick_index,
                            want - 1,
                            opts.camera_sync_timeout_s,
                            gcs.camera_heartbeats,
                        )
                    flight.flush_camera()
                gcs.heartbeat()
            pub.put(wire.LockstepDone(tick.tick_index, 0, _MISSION_PARTICIPANT_ID).pack())
            if not going:
                break
    finally:
        sub.undeclare()
        pub.undeclare()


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
        recorder = SimRecorder(
            session, out / GROUND_TRUTH, video_path=out / RAW_VIDEO if opts.video else None
        )
        sup.start(
            ManagedProcess("flight-sim", sim_argv(spec, ports, out, opts), out / "flight_sim.log", env=env)
        )
        done_pub = None
        if spec.clock == "lockstep":
            # start the companion only once we reach the simulator's lockstep (our done publisher
            # matches its subscriber): then nobody is still connecting when the ticks begin
            done_pub = session.declare_publisher(wire.keys().done(_MISSION_PARTICIPANT))
            _wait_supervised(
                sup,
                clock,
                "the simulator's lockstep did not come up on zenoh",
                lambda: done_pub.matching_status.matching,
                opts.connect_timeout_s,
            )
        sup.start(
            ManagedProcess(
                "companion",
                companion_argv(spec, ports, out, opts),
                out / "companion.log",
                env=env,
                fatal_markers=("companion run: cannot start",),
            )
        )
        if on_started is not None:
            on_started(sup)
        flight = Flight(spec, gcs, recorder, sup, clock, opts)
        if done_pub is not None:
            _fly_lockstep(flight, session, done_pub, opts)
        else:
            _fly_realtime(flight)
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
        stops = sup.stop_all(reverse=False)  # the simulator first: the companion then sees its clock stop
        if recorder is not None:
            recorder.close()
        if session is not None:
            session.close()
        if gcs is not None:
            gcs.close()
    state = flight.state if flight else FlightState()
    summary = summarize_run(
        spec,
        out,
        state,
        failure,
        opts.lost_min_frames,
        video_frames=recorder.video_frames if (recorder is not None and opts.video) else None,
    )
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
    p.add_argument(
        "--companion-set",
        action="append",
        default=[],
        metavar="A.B=C",
        help="override a companion config key (passed to `companion run --set`)",
    )
    p.add_argument("--video", action="store_true", help="also write DIR/annotated.mp4 (GT, estimate, CLE)")
    p.add_argument(
        "--land-wait-s",
        type=float,
        default=30.0,
        help="simulated seconds to wait for touchdown after the land command (0: do not wait)",
    )


def options_from_args(args: argparse.Namespace) -> RunnerOptions:
    return RunnerOptions(
        ports=RunnerPorts(args.vehicle_port, args.gcs_port, args.camera_port, args.zenoh),
        autopilot=args.autopilot,
        extra_companion_args=tuple(a for kv in args.companion_set for a in ("--set", kv)),
        video=args.video,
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
