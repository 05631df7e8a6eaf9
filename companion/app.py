"""The companion process: one :class:`Companion` and its per-tick step.

:class:`Companion` owns one of each stage (frame source -> :class:`TrackingPipeline` -> predictor
-> :class:`~companion.setpoint_policy.SetpointPolicy` (control laws, limits, geofence) ->
:class:`VehicleLink`, plus the MAVLink camera component and the flight log) and advances them in
:meth:`Companion.step`, once per loop tick, on an injected clock. :func:`run_realtime` paces the
steps on the wall clock; :mod:`companion.lockstep` drives them from the simulator's ticks on a
virtual clock.

What keeps a flight safe when its inputs fail, each step:

* frames stop (MAVLink alive): the frame watchdog of :class:`~companion.safety.Supervisor` coasts
  after ``safety.frame_timeout_s`` without a new frame and holds (zero velocity, gimbal held) once
  ``safety.coast_s`` has passed since the last usable observation, each with a STATUSTEXT. When
  frames come back the companion says so and **re-acquires**: still coasting, the tracker goes on
  from its last box (searching around it, or where the predictor says); after a blind hold, the
  tracker is re-initialised on the last good tracker box at the first new frame (not on the
  forecast: after seconds without frames an extrapolated box is far from anything seen, while the
  held vehicle and gimbal keep the target near where it was last seen), and a track that does
  not find it there is lost as any other.
* the camera fails (a read error, a backend exception): :class:`~companion.sources.recovery.SourceRecovery`
  reopens it with a bounded back-off on the clock, meanwhile the frame watchdog holds;
  if it cannot be brought back the step raises :class:`CameraFailed` and :func:`run_realtime`
  holds and returns exit code 1. A finite source (a file) that ends: hold, STATUSTEXT, exit 0.
* the autopilot's heartbeat is lost: one hold, then no setpoint at all (at most one step, so at
  most one control period, after ``safety.heartbeat_timeout_s``); following resumes from rest when
  it is back.
* every command is written to the flight log as it is sent (its own ``command`` record).

The other jobs live next door: the configuration in :mod:`companion.config`, track and stop
commands in :mod:`companion.commands`, what to send each control period in
:mod:`companion.setpoint_policy`, the flight-log records in :mod:`companion.flight_records`,
construction from a config in :mod:`companion.factory`.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
from typing import Any

from companion import commands
from companion.attitude import ATTITUDE_SOURCE_RECORD
from companion.camera_component import CameraComponent
from companion.camera_requests import TrackingReport, TrackOutcome
from companion.config import CompanionConfig
from companion.control import GimbalState
from companion.egomotion import CameraPose
from companion.factory import build_companion
from companion.flight_records import (
    COMMAND_RECORD,
    FORECAST_GUARD_RECORD,
    LoggedCommand,
    flight_records,
    forecast_count,
    guard_record,
    redrawn_forecast,
)
from companion.forecast_guard import GuardedPredictor
from companion.pipeline import Observation, TrackingPipeline
from companion.pose import AttitudeSource, camera_intrinsics, gimbal_state, vehicle_kinematics, with_attitude
from companion.reacquire import REACQUIRE_RECORD, REACQUIRED_REASON, SEARCH_REASONS, decision_record
from companion.safety import FenceCheck, HeartbeatWatchdog, Supervisor, TrackState, VehicleKinematics
from companion.setpoint_policy import SetpointPolicy
from companion.sources.base import Frame, FrameSource
from companion.sources.recovery import SourceEvent, SourceRecovery
from companion.sources.stamps import CAMERA_STAMP_RECORD
from companion.stats import CompanionStats
from companion.vehicle.base import VehicleLink
from companion.wire import CameraIntrinsics
from pvtpp.clock import Clock
from pvtpp.records.flightlog import FlightLogWriter
from pvtpp.types import Box

log = logging.getLogger(__name__)

# CompanionConfig, build_companion and forecast_count are re-exported for their importers
# (missions, tests, benchmarks): their homes are companion.config, .factory and .flight_records
__all__ = [
    "CameraFailed",
    "Companion",
    "CompanionConfig",
    "build_companion",
    "forecast_count",
    "run_realtime",
]


#: frames whose telemetry-built attitude is kept for the pipeline's second look-up (a few seconds)
_BUILT_ATTITUDE_KEPT = 256


class CameraFailed(RuntimeError):
    """The camera failed and could not be brought back: the companion holds and exits (code 1)."""


class Companion:
    def __init__(
        self,
        config: CompanionConfig,
        clock: Clock,
        source: FrameSource,
        pipeline: TrackingPipeline,
        vehicle: VehicleLink,
        camera: CameraComponent | None = None,
        log_writer: FlightLogWriter | None = None,
        ground_truth: Any = None,
        session: Any = None,
    ) -> None:
        self.config = config
        self.session = session  # the zenoh session (frames, ground truth, lockstep), closed last
        self.clock = clock
        self.source = source
        self.pipeline = pipeline
        self.vehicle = vehicle
        self.camera = camera
        self.log_writer = log_writer
        self.ground_truth = ground_truth
        sc = config.safety
        self.supervisor = Supervisor(sc.coast_s, sc.frame_timeout_s)
        self.watchdog = HeartbeatWatchdog(sc.heartbeat_timeout_s)
        self.recovery = SourceRecovery(sc.source_retry_s, sc.source_retry_max_s, sc.source_retry_attempts)
        self.stats = CompanionStats()
        self.policy = SetpointPolicy(
            config, vehicle, pipeline, self.supervisor, self.stats, self.say, self._write_command
        )
        self.newest: Frame | None = None
        self.track_mode = "none"
        self._t_next_sp: float | None = None
        self._t_next_hb: float | None = None
        self._auto_started = False
        self._attitude_source: AttitudeSource | None = None
        # frames whose attitude was built from telemetry (their intrinsics), newest last: the
        # pipeline asks again when it uses their box, with the telemetry after their exposure in
        self._built_attitude: dict[int, CameraIntrinsics] = {}
        pipeline.pose_source = self._pose_at_exposure
        self._stamp_logged = False

    @property
    def fence_hold(self) -> bool:
        """The geofence was breached: holding, not following, until a new track."""
        return self.policy.fence_hold

    # ----- inputs ------------------------------------------------------------------------------------
    def intrinsics(self) -> CameraIntrinsics | None:
        return camera_intrinsics(self.newest, self.config.camera.hfov_deg)

    def gimbal_state(self) -> GimbalState:
        return gimbal_state(self.newest, self.vehicle.state)

    def kinematics(self) -> VehicleKinematics | None:
        return vehicle_kinematics(self.vehicle.state, self.newest)

    def fence_check(self, kin: VehicleKinematics | None = None) -> FenceCheck | None:
        """The vehicle's offset from the geofence centre (home by default), or None if unknown."""
        return self.policy.fence_check(self.newest, kin)

    def report(self) -> TrackingReport:
        s = self.supervisor.state
        status = {"IDLE": "IDLE", "ACTIVE": "ACTIVE", "COASTING": "COASTING", "LOST": "ERROR"}[s.value]
        box = None
        w = h = 0
        if self.newest is not None:
            w, h = self.newest.width_px, self.newest.height_px
        if self.supervisor.following:
            p = self.pipeline.predict_at(self.clock.now_s())
            box = p.box if p is not None else None
        return TrackingReport(status, self.track_mode if s != TrackState.IDLE else "none", box, w, h)

    # ----- commands (companion.commands) -------------------------------------------------------------------
    def frame_problem(self, now_s: float) -> str | None:
        """Why tracking cannot start now (no frame yet, the newest one stale), or None."""
        return commands.frame_problem(self.newest, now_s, self.config.tracking.max_frame_age_s)

    def start_track(self, box: Box, now_s: float, mode: str = "rectangle") -> tuple[TrackOutcome, str]:
        """Start tracking ``box`` on the newest frame: ``(outcome, why)`` (:func:`companion.commands.start_track`)."""
        return commands.start_track(self, box, now_s, mode)

    def request_track(self, box: Box, now_s: float, mode: str = "rectangle") -> bool:
        """:meth:`start_track`, saying why on the camera link when it did not start."""
        return commands.request_track(self, box, now_s, mode)

    def request_stop(self, now_s: float, why: str = "stop command") -> None:
        """Stop tracking and hold at once."""
        commands.request_stop(self, now_s, why)

    def say(self, text: str) -> None:
        """A STATUSTEXT to the GCS on the camera link (nothing without a camera component)."""
        if self.camera is not None:
            self.camera.statustext(text)

    # ----- the step ------------------------------------------------------------------------------------
    def step(self) -> list[Observation]:
        now = self.clock.now_s()
        self.stats.steps += 1
        self.vehicle.poll(now)
        frames, events = self.recovery.poll(self.source, now)
        for ev in events:
            self._on_source_event(ev)
        frames = [self._with_attitude(f) for f in frames]
        if frames and not self._stamp_logged:
            self._log_camera_stamp(frames[0])
        if frames:
            self.pipeline.feed(frames)
            self._frames_back(frames[-1], now)
            self.newest = frames[-1]
            if self.camera is not None:
                self.camera.set_image_size(self.newest.width_px, self.newest.height_px)
            self._write_redrawn_forecast(self.newest, now)
        if self.camera is not None:
            for req in self.camera.poll(now, self.report()):
                commands.handle_request(self, req, now)
        self._maybe_auto_start(now)
        observations = self.pipeline.step(now)
        for o in observations:
            if o.reason == REACQUIRED_REASON:
                self._reacquired(o)
            self.supervisor.observe(o.t_done_s, o.valid, o.reason)
        self.policy.observe(frames, observations)
        sup = self.supervisor
        was_blind = sup.blind
        ch = sup.update(now)
        if ch is not None and ch.new == TrackState.LOST:
            self.say(f"{'video' if sup.lost_blind else 'target'} lost: holding ({ch.why})"[:50])
            if sup.lost_blind or not self.pipeline.begin_search(now):
                self.pipeline.stop()
            else:
                self.say(f"searching for the target (up to {self.config.tracking.reacquire.max_s:g} s)"[:50])
        elif self.pipeline.searching and self.pipeline.reacquire.expired(now):  # type: ignore[union-attr]
            self.pipeline.stop()
            log.info("target not re-acquired at t=%.3f: holding", now)
            self.say(f"target not re-acquired in {self.config.tracking.reacquire.max_s:g} s: holding"[:50])
        elif sup.blind and not was_blind:
            self.stats.frame_timeouts += 1
            self.say(f"video stalled: coasting (no frame for {now - (sup.t_last_frame_s or now):.1f} s)"[:50])
        ok, msg = self.watchdog.check(now, self.vehicle.state.t_last_heartbeat_s)
        if msg:
            self.say(msg[:50])
            if not ok:
                self.policy.link_lost(now, self.newest)
        if self._t_next_hb is None or now >= self._t_next_hb:
            self.vehicle.heartbeat(now)
            self._t_next_hb = now + 1.0
        if self._t_next_sp is None:
            self._t_next_sp = now
        if now >= self._t_next_sp - 1e-9:
            self.policy.control(now, ok, self.newest)
            self._t_next_sp += self.policy.period_s
            if self._t_next_sp <= now:  # we fell behind (a slow step): do not burst to catch up
                self._t_next_sp = now + self.policy.period_s
        if self.camera is not None:
            self.camera.tick(now, self.report())
        self._write_records(observations)
        if self.recovery.fatal is not None:
            raise CameraFailed(self.recovery.fatal)
        return observations

    def _reacquired(self, o: Observation) -> None:
        """The lost target was re-acquired on ``o`` (:mod:`companion.reacquire`): ACTIVE, and
        following resumes from rest (the world-frame target estimate too: nothing across the gap)."""
        self.stats.target_reacquisitions += 1
        self.policy.resume()
        self.policy.target.reset()
        self.supervisor.start(o.t_done_s, "target re-acquired")
        self.say("target re-acquired: following")

    # ----- frames stopped, camera failed ------------------------------------------------------------
    def _frames_back(self, frame: Frame, now_s: float) -> None:
        """A new frame arrived: the frame watchdog is fed; after a blind spell, say so and re-acquire."""
        sup = self.supervisor
        lost_blind = sup.lost_blind
        if not sup.frame_arrived(now_s):
            return
        if not lost_blind:  # still coasting: the tracker goes on from its last box
            log.info("frames back at t=%.3f while coasting", now_s)
            self.say("video back: tracking")
            return
        last = self.pipeline.last_valid
        box = last.output.box if last is not None and last.output is not None else None
        if box is None:
            self.say("video back: no box to re-acquire")
            return
        try:
            self.pipeline.start(frame, box.clipped(frame.width_px, frame.height_px))
        except Exception as exc:  # a tracker's init may raise anything: stay in the hold
            log.warning("re-acquisition on frame %d failed: %s", frame.frame_index, exc)
            self.pipeline.stop()
            self.say("video back: re-acquisition failed")
            return
        self.stats.reacquisitions += 1
        self.policy.resume()
        sup.start(now_s, "frames back: re-acquiring")
        self.say("video back: re-acquiring")

    def _with_attitude(self, frame: Frame) -> Frame:
        """The frame with its camera attitude (``camera.attitude``); a change of where it came from
        is one ``attitude_source`` record (none while every frame carries its own, the default)."""
        cam = self.config.camera
        frame, src = with_attitude(frame, cam.attitude, self.vehicle.attitude, cam.hfov_deg)
        if src == "telemetry" and frame.header is not None:
            self._built_attitude[frame.frame_index] = frame.header.intrinsics
            if len(self._built_attitude) > _BUILT_ATTITUDE_KEPT:
                del self._built_attitude[next(iter(self._built_attitude))]
        if src != self._attitude_source:
            if not (self._attitude_source is None and src == "header"):
                log.info("frame %d: camera attitude from %s", frame.frame_index, src)
                payload = {"frame_index": frame.frame_index, "source": src}
                self._write_other(ATTITUDE_SOURCE_RECORD, payload, frame.frame_index)
            self._attitude_source = src
        return frame

    def _pose_at_exposure(self, frame: Frame) -> CameraPose | None:
        """The camera attitude at ``frame``'s exposure from the telemetry buffered now (None: the
        frame's attitude is its own header's)."""
        intr = self._built_attitude.get(frame.frame_index)
        telemetry = self.vehicle.attitude
        if intr is None or telemetry is None:
            return None
        h = telemetry.header_for(frame.frame_index, frame.t_capture_s, intr, count=False)
        return CameraPose.from_header(h) if h is not None else None

    def _log_camera_stamp(self, frame: Frame) -> None:
        """One ``camera_stamp`` record for a camera without exposure times: how its frames are
        stamped and the stamp's uncertainty (none for frames that carry their own times)."""
        self._stamp_logged = True
        a = self.source.arrival_stamp
        if a is not None:
            payload = {
                "frame_index": frame.frame_index,
                "stamp": self.source.stamp_kind,
                **dataclasses.asdict(a),
            }
            self._write_other(CAMERA_STAMP_RECORD, payload, frame.frame_index)

    def _on_source_event(self, ev: SourceEvent) -> None:
        if ev.kind == "failed":
            self.stats.source_failures += 1
        self.say(ev.text[:50])

    def hold_and_say(self, why: str) -> None:
        """On the way out: hold (zero velocity, gimbal held) if the vehicle was being commanded, and say why."""
        now = self.clock.now_s()
        if self.policy.commanding and self.watchdog.ok:
            self.policy.hold(now, self.newest)
        self.say(why[:50])

    def _maybe_auto_start(self, now_s: float) -> None:
        if self._auto_started or self.newest is None:
            return
        t = self.config.tracking
        box = None
        if t.init_box_xywh is not None:
            box = Box.from_xywh(t.init_box_xywh)
        elif t.init_from_ground_truth and self.ground_truth is not None:
            g = self.ground_truth.box_xywh(self.newest.frame_index)
            box = Box.from_xywh(g) if g is not None else None
        if box is not None:
            self._auto_started = True
            self.request_track(box, now_s, "rectangle")

    # ----- flight log (records built by companion.flight_records) -------------------------------------------
    def _write_redrawn_forecast(self, frame: Frame, now_s: float) -> None:
        if self.log_writer is None:
            return
        f = redrawn_forecast(self.pipeline, frame, now_s)
        if f is None:
            return
        try:
            self.log_writer.write_prediction(f.target_frame, f.box_xywh, f.t_made_s, f.based_on_frame)
        except ValueError as exc:
            self.stats.log_errors += 1
            log.error("flight-log forecast for frame %d not written: %s", frame.frame_index, exc)

    def _write_other(self, kind: str, payload: dict[str, Any], frame_index: int) -> None:
        if self.log_writer is None:
            return
        try:
            self.log_writer.write_record(kind, payload)
        except ValueError as exc:
            self.stats.log_errors += 1
            log.error("flight-log %s record for frame %d not written: %s", kind, frame_index, exc)

    def _write_command(self, cmd: LoggedCommand) -> None:
        """One command, written as it is sent (a kill loses at most the line being written)."""
        if self.log_writer is None:
            return
        try:
            self.log_writer.write_record(COMMAND_RECORD, cmd.as_record())
        except ValueError as exc:
            self.stats.log_errors += 1
            log.error("flight-log command at t=%.3f not written: %s", cmd.t_s, exc)
            return
        self.stats.commands_logged += 1

    def _write_records(self, observations: list[Observation]) -> None:
        if not observations:
            return
        guard = self.pipeline.predictor
        if isinstance(guard, GuardedPredictor):
            for d in guard.take_decisions():
                self._write_other(FORECAST_GUARD_RECORD, guard_record(d), d.frame_index)
        reacq = self.pipeline.reacquire
        if reacq is not None:
            for r in reacq.take_decisions():
                self._write_other(REACQUIRE_RECORD, decision_record(r, reacq.config.frames), r.frame_index)
            # a search frame is its reacquire record alone: no frame record, so the estimate scored
            # meanwhile stays what it was at LOST (as without re-acquisition), not a refused candidate
            observations = [o for o in observations if o.reason not in SEARCH_REASONS]
            if not observations:
                return
        g = self.gimbal_state()
        records = flight_records(
            observations,
            pipe=self.pipeline,
            newest=self.newest,
            status=self.supervisor.state.value,
            gimbal_deg=(g.pitch_deg, g.yaw_deg),
            vehicle=self.vehicle.state.as_log(),
            ground_truth=self.ground_truth,
        )
        for rec in records:
            if self.log_writer is not None:
                try:
                    self.log_writer.write(rec)
                except ValueError as exc:  # a non-finite value slipped into a record: say which
                    self.stats.log_errors += 1
                    log.error("flight-log record for frame %d not written: %s", rec.frame_index, exc)
                    continue
            self.stats.records += 1

    def close(self) -> None:
        for part in (
            self.pipeline,
            self.source,
            self.vehicle,
            self.camera,
            self.log_writer,
            self.ground_truth,
        ):
            if part is None:
                continue
            try:
                part.close()
            except Exception as exc:  # closing one part must not leave the others open
                log.warning("closing %s: %s", type(part).__name__, exc)


def run_realtime(companion: Companion, stop: threading.Event, duration_s: float | None = None) -> int:
    """Step at ``control.loop_hz`` on the companion's (wall) clock until ``stop``, ``duration_s``,
    the end of a finite source or a fatal error; hold on the way out (:meth:`Companion.hold_and_say`).

    Returns the exit code: 0 (stopped on request, after ``duration_s``, a file that ended), 1 (a
    fatal error: the camera could not be brought back, an exception out of a step).
    """
    clock = companion.clock
    period = 1.0 / companion.config.control.loop_hz
    t0 = clock.now_s()
    t_next = t0
    try:
        while not stop.is_set():
            companion.step()
            if companion.source.exhausted():
                log.info("camera source ended: holding, stopping")
                companion.hold_and_say("camera source ended: holding")
                return 0
            t_next += period
            now = clock.now_s()
            if duration_s is not None and now - t0 >= duration_s:
                break
            if t_next < now:
                t_next = now
            clock.wait_until(t_next, timeout_s=period * 2)
    except CameraFailed as exc:
        log.error("stopping: %s", exc)
        companion.hold_and_say("camera lost: holding, companion exits")
        return 1
    except Exception as exc:  # fatal: hold first, then the caller reports it (exit 1)
        log.exception("companion step failed: %s", exc)
        companion.hold_and_say(f"companion error: holding ({type(exc).__name__})")
        return 1
    companion.hold_and_say("companion stopping: holding")
    return 0
