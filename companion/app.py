"""The companion process: configuration, wiring, and the per-tick step.

:class:`Companion` owns one of each stage (frame source -> :class:`TrackingPipeline` -> predictor
-> :mod:`companion.control` -> :mod:`companion.safety` -> :class:`VehicleLink`, plus the MAVLink
camera component and the flight log) and advances them in :meth:`Companion.step`, once per loop
tick, on an injected clock. :func:`run_realtime` paces the steps on the wall clock;
:mod:`companion.lockstep` drives them from the simulator's ticks on a virtual clock.

Setpoints: every control period the controller asks the predictor for the box at the time the
setpoint takes effect (``now + tracking.actuation_delay_s``), not where the target was in the
processed frame, and turns it into gimbal and body-velocity setpoints; limits come last and a
setpoint with a non-finite value is dropped (counted) instead of sent.
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass, field
from typing import Any, Literal

from companion.camera_component import (
    CameraComponent,
    StopRequest,
    TrackingReport,
    TrackPointRequest,
    TrackRectRequest,
)
from companion.control import (
    FollowConfig,
    GimbalConfig,
    GimbalController,
    GimbalSetpoint,
    GimbalState,
    VehicleFollower,
    VelocitySetpoint,
)
from companion.flightlog import FlightLogWriter, FlightRecord, box_or_none, cle_px, num_or_none
from companion.mavlink_ids import COMPONENT_CAMERA, COMPONENT_ONBOARD_COMPUTER
from companion.pipeline import Observation, TrackingPipeline, resolve_latency
from companion.safety import (
    FenceCheck,
    Geofence,
    HeartbeatWatchdog,
    Limiter,
    SafetyConfig,
    Supervisor,
    TrackState,
    VehicleKinematics,
    all_finite,
)
from companion.sources.base import Frame, FrameSource
from companion.vehicle.base import FollowTargetFix, LinkError, VehicleLink
from companion.wire import CameraIntrinsics
from pvtpp.clock import Clock
from pvtpp.types import Box

log = logging.getLogger(__name__)

#: the shipped defaults (registry ids); see docs/companion.md
DEFAULT_TRACKER = "default"  # the trackers package's trained default (siamrpn-tiny today)
DEFAULT_PREDICTOR = "pvtpp-m"


# ----- configuration ----------------------------------------------------------------------------------
@dataclass
class FollowTargetConfig:
    enabled: bool = False
    system_id: int = 2  # FOLLOW_TARGET's own sysid (ArduPilot: FOLL_SYSID must match)
    rate_hz: float = 10.0


@dataclass
class VehicleConfig:
    url: str = "udpin:0.0.0.0:14540"
    backend: Literal["pymavlink", "mavsdk"] = "pymavlink"
    system_id: int = 1
    component_id: int = COMPONENT_ONBOARD_COMPUTER
    autopilot: Literal["auto", "px4", "ardupilot", "generic"] = "auto"
    engage: bool = True  # switch to OFFBOARD / GUIDED when tracking starts
    stream_before_mode: int = 10
    take_gimbal_control: bool = True
    follow_target: FollowTargetConfig = field(default_factory=FollowTargetConfig)


@dataclass
class CameraConfig:
    url: str = "zenoh:"
    # zenoh capture stamps: sender's times synced onto our clock; lockstep always uses "sender"
    stamp: Literal["sender", "synced", "arrival"] = "synced"
    hfov_deg: float = 90.0  # intrinsics for sources whose frames carry none


@dataclass
class GcsConfig:
    url: str = "udpout:127.0.0.1:14550"  # or "vehicle": share the autopilot link (GCS via its routing)
    enabled: bool = True
    component_id: int = COMPONENT_CAMERA
    camera_device_id: int = 0
    status_interval_s: float = 0.0  # until a GCS asks with SET_MESSAGE_INTERVAL


@dataclass
class TrackingConfig:
    tracker: str = DEFAULT_TRACKER
    tracker_checkpoint: str | None = None
    predictor: str = DEFAULT_PREDICTOR
    predictor_checkpoint: str | None = None
    fps: float = 30.0
    min_score: float = 0.2
    latency: str = "measured"  # or "45ms" / a LATENCY_PROFILES id (emulated)
    seed: int = 0
    predictor_latency_ms: float = 0.0  # emulated predictor cost added to each result
    actuation_delay_s: float = 0.05  # when a setpoint takes effect after it is sent
    init_box_xywh: list[float] | None = None  # start tracking this box on the first frame
    init_from_ground_truth: bool = False  # simulation: start on the ground-truth box
    # a track command is TEMPORARILY_REJECTED when the newest frame is older than this
    max_frame_age_s: float = 1.0
    # predict in a camera-rotation-free frame (frames with attitude headers); not for "none",
    # which stays the plain latest tracker box, unless ego_motion_for_none (an ablation: the latest
    # box held still in the world and redrawn for each frame's camera attitude)
    ego_motion: bool = True
    ego_motion_for_none: bool = False
    # where a Siamese tracker searches each frame: pre-forecast | forecast | off (companion.pipeline.SEARCH_HINTS)
    search_hint: Literal["pre-forecast", "forecast", "off"] = "pre-forecast"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_frame_age_s) and self.max_frame_age_s > 0):
            raise ValueError(f"tracking.max_frame_age_s must be > 0, got {self.max_frame_age_s}")


@dataclass
class ControlConfig:
    rate_hz: float = 20.0  # setpoint stream (>= 10 Hz)
    loop_hz: float = 100.0  # real-time step rate
    gimbal: GimbalConfig = field(default_factory=GimbalConfig)
    follow: FollowConfig = field(default_factory=FollowConfig)

    def __post_init__(self) -> None:
        if self.rate_hz < 10.0:
            raise ValueError(f"control.rate_hz must be >= 10 (autopilots want >= 10 Hz), got {self.rate_hz}")
        if self.loop_hz < self.rate_hz:
            raise ValueError(f"control.loop_hz ({self.loop_hz}) must be >= control.rate_hz ({self.rate_hz})")


@dataclass
class LogConfig:
    path: str = "out/companion/flight.jsonl"
    fsync: bool = False
    ground_truth: bool = True  # live CLE from the sim's ground-truth key (zenoh cameras)


@dataclass
class LockstepConfig:
    enabled: bool = False
    participant: str = "companion"
    participant_id: int = 1
    timeout_s: float = 30.0
    wait_ground_truth: bool = True  # one GroundTruth per frame before each tick is handled


@dataclass
class CompanionConfig:
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    gcs: GcsConfig = field(default_factory=GcsConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    log: LogConfig = field(default_factory=LogConfig)
    lockstep: LockstepConfig = field(default_factory=LockstepConfig)
    namespace: str = "pvtpp"

    def __post_init__(self) -> None:
        problem = lockstep_problem(self)
        if problem is not None:
            raise ValueError(problem)


def lockstep_problem(config: CompanionConfig) -> str | None:
    """Why this configuration cannot run in lockstep (None: it can, or lockstep is off)."""
    if config.lockstep.enabled and config.vehicle.backend == "mavsdk":
        from companion.vehicle.mavsdk_link import LOCKSTEP_UNSUPPORTED

        return f"lockstep.enabled with vehicle.backend mavsdk: {LOCKSTEP_UNSUPPORTED}"
    return None


@dataclass
class CompanionStats:
    steps: int = 0
    velocity_sent: int = 0
    gimbal_sent: int = 0
    follow_target_sent: int = 0
    suppressed_no_heartbeat: int = 0
    suppressed_non_finite: int = 0
    geofence_breaches: int = 0
    track_requests: int = 0
    stop_requests: int = 0
    records: int = 0
    log_errors: int = 0


def _r(v: float) -> float | None:
    return round(v, 6) if math.isfinite(v) else None


def _loggable(box: Box) -> bool:
    """A forecast box the flight log can hold (finite, sizes not negative)."""
    return box.is_finite() and box.w_px >= 0 and box.h_px >= 0


def forecast_count(latency_s: float, fps: float) -> int:
    """How many frames a result's logged forecasts cover: :func:`pvtpp.schedule.forecast_horizon`
    (the bench runner's rule) for a latency of ``latency_s`` at ``fps``."""
    from pvtpp.schedule import forecast_horizon

    return forecast_horizon(latency_s * fps)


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
        self.supervisor = Supervisor(config.safety.coast_s)
        self.watchdog = HeartbeatWatchdog(config.safety.heartbeat_timeout_s)
        self.gimbal_ctrl = GimbalController(config.control.gimbal)
        self.follower = VehicleFollower(config.control.follow)
        self.limiter = Limiter(config.safety.limits)
        self.geofence = Geofence(config.safety.limits)
        self.fence_hold = False  # the fence was breached: holding, not following, until a new track
        self.period_s = 1.0 / config.control.rate_hz
        self.stats = CompanionStats()
        self.newest: Frame | None = None
        self.track_mode = "none"
        self.commanding = False  # the vehicle has been commanded since the last track start
        self._gimbal_taken = False
        self._t_next_sp: float | None = None
        self._t_next_hb: float | None = None
        self._t_next_follow: float | None = None
        self._pending_cmds: list[dict[str, Any]] = []
        self._auto_started = False

    # ----- inputs ------------------------------------------------------------------------------------
    def intrinsics(self) -> CameraIntrinsics | None:
        f = self.newest
        if f is None:
            return None
        if f.intrinsics is not None:
            return f.intrinsics
        return CameraIntrinsics.from_hfov(f.width_px, f.height_px, self.config.camera.hfov_deg)

    def gimbal_state(self) -> GimbalState:
        f = self.newest
        if f is not None and f.header is not None:
            return GimbalState(f.header.gimbal_pitch_deg, f.header.gimbal_yaw_deg)
        st = self.vehicle.state
        if math.isfinite(st.gimbal_pitch_deg) and math.isfinite(st.gimbal_yaw_deg):
            return GimbalState(st.gimbal_pitch_deg, st.gimbal_yaw_deg)
        return GimbalState(0.0, 0.0)

    def kinematics(self) -> VehicleKinematics | None:
        st = self.vehicle.state
        if all_finite((st.north_m, st.east_m, st.down_m, st.yaw_deg)):
            return VehicleKinematics(st.north_m, st.east_m, st.down_m, math.radians(st.yaw_deg))
        f = self.newest
        if f is not None and f.header is not None:
            h = f.header
            return VehicleKinematics(
                h.vehicle_north_m, h.vehicle_east_m, h.vehicle_down_m, math.radians(h.vehicle_yaw_deg)
            )
        return None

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

    # ----- commands ------------------------------------------------------------------------------------
    def frame_problem(self, now_s: float) -> str | None:
        """Why tracking cannot start now (no frame yet, the newest one stale), or None."""
        f = self.newest
        if f is None:
            return "no video frame yet"
        age = now_s - f.t_capture_s
        if age > self.config.tracking.max_frame_age_s:
            return f"newest frame is {age:.1f} s old"
        return None

    def start_track(self, box: Box, now_s: float, mode: str = "rectangle") -> tuple[str, str]:
        """Start tracking ``box`` on the newest frame: ``(outcome, why)``.

        ``accepted`` once the tracker was initialised on that frame; ``temporarily_rejected``
        when there is no frame or the newest one is older than ``tracking.max_frame_age_s``
        (nothing changes); ``failed`` when the tracker's init raised (a track in progress is
        stopped: its tracker state is gone).
        """
        problem = self.frame_problem(now_s)
        if problem is not None:
            return "temporarily_rejected", problem
        frame = self.newest
        box = box.clipped(frame.width_px, frame.height_px)
        try:
            self.pipeline.start(frame, box)
        except Exception as exc:  # a tracker's init may raise anything; the GCS must hear of it
            log.warning("tracker init on frame %d failed: %s", frame.frame_index, exc, exc_info=True)
            self.pipeline.stop()
            if self.supervisor.following:
                self.supervisor.stop(now_s, "tracker init failed")
                self.track_mode = "none"
                if self.commanding and self.watchdog.ok:
                    self._send_hold(now_s)
                self.supervisor.stop_pending = False
            return "failed", f"tracker init: {exc}"
        self.stats.track_requests += 1
        self.track_mode = mode
        self.fence_hold = False  # checked again at the next control period
        self.gimbal_ctrl.reset()
        self.follower.reset()
        self.vehicle.disengage()  # a new tracking session is a new engagement (mode handshake)
        self.supervisor.start(now_s)
        return "accepted", ""

    def request_track(self, box: Box, now_s: float, mode: str = "rectangle") -> bool:
        """:meth:`start_track`, saying why on the camera link when it did not start."""
        outcome, why = self.start_track(box, now_s, mode)
        if outcome != "accepted":
            log.warning("track request %s: %s", outcome.replace("_", " "), why)
            self._say(f"track {'rejected' if outcome == 'temporarily_rejected' else 'failed'}: {why}"[:50])
        return outcome == "accepted"

    def request_stop(self, now_s: float, why: str = "stop command") -> None:
        self.stats.stop_requests += 1
        self.pipeline.stop()
        self.supervisor.stop(now_s, why)
        self.track_mode = "none"
        if self.commanding and self.watchdog.ok:
            self._send_hold(now_s)  # zero velocity at once, not at the next control period
        self.supervisor.stop_pending = False

    def _handle_request(self, req: object, now_s: float) -> None:
        if isinstance(req, StopRequest):
            self.request_stop(now_s)
            return
        if not isinstance(req, (TrackRectRequest, TrackPointRequest)):
            return
        frame = self.newest
        if frame is None:
            outcome, why = "temporarily_rejected", "no video frame yet"
        else:
            mode = "rectangle" if isinstance(req, TrackRectRequest) else "point"
            outcome, why = self.start_track(req.to_box(frame.width_px, frame.height_px), now_s, mode)
        self.camera.answer(req, now_s, outcome, why)

    # ----- the step ------------------------------------------------------------------------------------
    def step(self) -> list[Observation]:
        now = self.clock.now_s()
        self.stats.steps += 1
        self.vehicle.poll(now)
        frames = self.source.poll()
        if frames:
            self.pipeline.feed(frames)
            self.newest = frames[-1]
            if self.camera is not None:
                self.camera.set_image_size(self.newest.width_px, self.newest.height_px)
            self._redraw_forecast(self.newest, now)
        if self.camera is not None:
            for req in self.camera.poll(now, self.report()):
                self._handle_request(req, now)
        self._maybe_auto_start(now)
        observations = self.pipeline.step(now)
        for o in observations:
            self.supervisor.observe(o.t_done_s, o.valid, o.reason)
        ch = self.supervisor.update(now)
        if ch is not None and ch.new == TrackState.LOST:
            self.pipeline.stop()
            self._say(f"target lost: holding ({ch.why})"[:50])
        ok, msg = self.watchdog.check(now, self.vehicle.state.t_last_heartbeat_s)
        if msg:
            self._say(msg[:50])
        if self._t_next_hb is None or now >= self._t_next_hb:
            self.vehicle.heartbeat(now)
            self._t_next_hb = now + 1.0
        if self._t_next_sp is None:
            self._t_next_sp = now
        if now >= self._t_next_sp - 1e-9:
            self._control(now, ok)
            self._t_next_sp += self.period_s
            if self._t_next_sp <= now:  # we fell behind (a slow step): do not burst to catch up
                self._t_next_sp = now + self.period_s
        if self.camera is not None:
            self.camera.tick(now, self.report())
        self._write_records(observations, now)
        return observations

    def _say(self, text: str) -> None:
        if self.camera is not None:
            self.camera.statustext(text)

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

    # ----- control -------------------------------------------------------------------------------------
    def _log_cmd(self, now_s: float, kind: str, values: tuple[float, ...], **extra: Any) -> None:
        self._pending_cmds.append(
            {"t_s": round(now_s, 6), "type": kind, "v": [_r(v) for v in values], **extra}
        )

    def _send(self, vsp: VelocitySetpoint | None, gsp: GimbalSetpoint | None, now_s: float) -> bool:
        vals: list[float] = []
        if vsp is not None:
            vals += vsp.values()
        if gsp is not None:
            vals += gsp.used_values()
        if not all_finite(vals):
            self.stats.suppressed_non_finite += 1
            log.warning("non-finite setpoint suppressed at t=%.3f: %s %s", now_s, vsp, gsp)
            return False
        if self.config.vehicle.take_gimbal_control and not self._gimbal_taken and gsp is not None:
            self.vehicle.take_gimbal_control(now_s)
            self._gimbal_taken = True
        try:
            if vsp is not None:
                self.vehicle.send_velocity(vsp, now_s)
                self.stats.velocity_sent += 1
                self._log_cmd(now_s, "velocity_body", vsp.values())
            if gsp is not None:
                self.vehicle.send_gimbal(gsp, now_s)
                self.stats.gimbal_sent += 1
                self._log_cmd(now_s, f"gimbal_{gsp.mode}", gsp.used_values())
        except LinkError as exc:  # the link's own guard; should not happen after the check above
            log.error("setpoint not sent: %s", exc)
            return False
        self.commanding = True
        # only an active tracking session asks for the control mode; holding after a stop or a
        # loss streams zero setpoints in whatever mode the autopilot is in (a GCS may have landed it)
        if self.config.vehicle.engage and self.supervisor.state in (TrackState.ACTIVE, TrackState.COASTING):
            self.vehicle.engage(now_s)
        return True

    def _hold_gimbal(self) -> GimbalSetpoint:
        g = self.gimbal_state()
        if self.config.control.gimbal.mode == "angle":
            return GimbalSetpoint(
                "angle", pitch_rad=math.radians(g.pitch_deg), yaw_rad=math.radians(g.yaw_deg)
            )
        return GimbalSetpoint("rate")

    def _send_hold(self, now_s: float) -> None:
        zero = VelocitySetpoint.zero()
        self.limiter.reset(zero)
        self._send(zero, self._hold_gimbal(), now_s)

    def _control(self, now_s: float, heartbeat_ok: bool) -> None:
        if not heartbeat_ok:
            if self.commanding or self.supervisor.state != TrackState.IDLE:
                self.stats.suppressed_no_heartbeat += 1
            return
        state = self.supervisor.state
        if state in (TrackState.LOST,) or (state == TrackState.IDLE and self.commanding):
            self._send_hold(now_s)
            return
        if not self.supervisor.following:
            return
        t_eff = now_s + self.config.tracking.actuation_delay_s
        p = self.pipeline.predict_at(t_eff)
        p2 = self.pipeline.predict_at(t_eff + self.config.control.gimbal.ff_dt_s)
        intr = self.intrinsics()
        if p is None or intr is None:
            self.stats.suppressed_non_finite += 1
            return
        g = self.gimbal_state()
        # a stabilised forecast moves with the target's world angular rate; the gimbal's angles are
        # body-relative, so the body's own commanded turn is taken off it (a raw-image forecast's
        # motion is already relative to the camera)
        prev = self.limiter.previous
        body_yaw_rate = prev.yaw_rate_rad_s if prev is not None and self.pipeline.stabilised else 0.0
        gsp = self.gimbal_ctrl.update(
            p.box, p2.box if p2 is not None else None, intr, g, self.period_s, body_yaw_rate
        )
        kin = self.kinematics()
        fence = self.fence_check(kin)
        if fence is not None and fence.outside and not self.fence_hold:
            self.fence_hold = True
            self.stats.geofence_breaches += 1
            log.warning(
                "geofence breached at t=%.3f: %.1f m from %s (radius %.1f m): holding, following stopped",
                now_s,
                fence.distance_m,
                fence.centre,
                fence.radius_m,
            )
            self._say(f"geofence: {fence.distance_m:.0f} m from {fence.centre}, holding"[:50])
        if self.fence_hold:
            # hold position (zero velocity, no FOLLOW_TARGET); the gimbal keeps the target in view
            zero = VelocitySetpoint.zero()
            self.limiter.reset(zero)
            self._send(zero, gsp, now_s)
            return
        height = -kin.down_m if kin is not None else math.nan
        st = self.vehicle.state
        est = self.follower.estimate(
            p.box, intr, g, height, st.pitch_deg if math.isfinite(st.pitch_deg) else 0.0
        )
        v_ne = (st.vn_m_s, st.ve_m_s) if all_finite((st.vn_m_s, st.ve_m_s)) else None
        fsp = self.follower.update(est, now_s, v_ne, kin.yaw_rad if kin is not None else None)
        vsp = self.limiter.apply(fsp, kin, self.period_s, fence)
        if self._send(vsp, gsp, now_s):
            self._maybe_follow_target(est, kin, now_s)

    def fence_check(self, kin: VehicleKinematics | None = None) -> FenceCheck | None:
        """The vehicle's offset from the geofence centre (home by default), or None if unknown."""
        kin = kin if kin is not None else self.kinematics()
        st = self.vehicle.state
        return self.geofence.check(
            kin.north_m if kin is not None else math.nan,
            kin.east_m if kin is not None else math.nan,
            st.lat_deg,
            st.lon_deg,
            home_north_m=st.home_north_m,
            home_east_m=st.home_east_m,
            home_lat_deg=st.home_lat_deg,
            home_lon_deg=st.home_lon_deg,
        )

    def _maybe_follow_target(self, est: Any, kin: VehicleKinematics | None, now_s: float) -> None:
        ft = self.config.vehicle.follow_target
        if not ft.enabled or est is None or kin is None:
            return
        if self._t_next_follow is not None and now_s < self._t_next_follow - 1e-9:
            return
        st = self.vehicle.state
        if not all_finite((st.lat_deg, st.lon_deg, st.alt_amsl_m)):
            return
        bearing = kin.yaw_rad + est.bearing_body_rad
        dn, de = est.range_m * math.cos(bearing), est.range_m * math.sin(bearing)
        lat = st.lat_deg + math.degrees(dn / 6_378_137.0)
        lon = st.lon_deg + math.degrees(de / (6_378_137.0 * math.cos(math.radians(st.lat_deg))))
        alt = st.alt_amsl_m + kin.down_m  # the ground under the vehicle (flat ground)
        fix = FollowTargetFix(lat, lon, alt)
        try:
            self.vehicle.send_follow_target(fix, now_s)
        except LinkError as exc:
            log.warning("FOLLOW_TARGET not sent: %s", exc)
            return
        self.stats.follow_target_sent += 1
        self._log_cmd(now_s, "follow_target", (lat, lon, alt))
        self._t_next_follow = (self._t_next_follow or now_s) + 1.0 / ft.rate_hz

    # ----- flight log --------------------------------------------------------------------------------
    def _redraw_forecast(self, frame: Frame, now_s: float) -> None:
        """Log the forecast for a frame that just arrived, drawn for that frame's camera attitude.

        A stabilised forecast is the target's direction in the world; the pixels it falls on depend
        on where the camera points. The forecasts logged with the last result used the attitude of
        the newest frame then; this one uses the frame's own header, which the companion has now,
        before the next exposure. (Raw-image forecasts gain nothing from it and are not redrawn.)
        The predictor's state is the one the last result left, so this is a reprojection of the
        same forecast; it is stamped at the frame's arrival (no emulated predictor cost: an
        implementation keeps the stabilised forecast and only redraws it, microseconds).
        """
        pipe = self.pipeline
        if self.log_writer is None or not pipe.active or not pipe.stabilised:
            return
        preds = pipe.predict_frames([float(frame.frame_index)])
        if not preds:
            return
        p = preds[0]
        if not _loggable(p.box):
            return
        try:
            self.log_writer.write_prediction(
                frame.frame_index, p.box.to_xywh(), pipe.world_s(now_s), p.based_on_frame
            )
        except ValueError as exc:
            self.stats.log_errors += 1
            log.error("flight-log forecast for frame %d not written: %s", frame.frame_index, exc)

    def _forecasts(self, o: Observation, n: int | None = None) -> list[dict[str, Any]]:
        """rawio forecasts made when ``o`` became available, for ``n`` frames from the current one
        (default: enough to reach the next result if it takes as long as this one, at least 3).

        The first is the frame being shown at t_done (the newest exposed by then): under the e-LAE
        pairing its estimate is whatever is known before the next exposure, so a forecast made now
        is the freshest one for it; skipping it would score that frame on an older forecast.
        """
        pipe = self.pipeline
        if not pipe.active:
            return []
        first = math.floor(pipe.frame_at(o.t_done_s) + 1e-6)  # a result exactly at an exposure: that frame
        if n is None:
            n = forecast_count(o.t_done_s - o.t_start_s, pipe.predictor.fps)
        targets = [float(first + k) for k in range(n)]
        preds = pipe.predict_frames(targets)
        if preds is None:
            return []
        t_made = round(pipe.world_s(o.t_done_s), 9)
        return [
            {"target_frame": int(p.target_frame), "box_xywh": box_or_none(p.box), "t_made_s": t_made}
            for p in preds
            if _loggable(p.box)
        ]

    def _write_records(self, observations: list[Observation], now_s: float) -> None:
        if not observations:
            return
        pipe = self.pipeline
        newest = self.newest
        pred_frame = newest.frame_index if newest is not None else None
        pred = pipe.predict_at(newest.t_capture_s) if newest is not None else None
        g = self.gimbal_state()
        gimbal = {"pitch_deg": _r(g.pitch_deg), "yaw_deg": _r(g.yaw_deg)}
        vehicle = self.vehicle.state.as_log()
        offset = pipe.world_s(0.0) * -1.0
        for i, o in enumerate(observations):
            last = i == len(observations) - 1
            box = box_or_none(o.box) if o.output is not None else None
            gt = self.ground_truth.box_xywh(o.frame_index) if self.ground_truth is not None else None
            gtp = self.ground_truth.box_xywh(pred_frame) if (self.ground_truth is not None and last) else None
            pbox = box_or_none(pred.box) if (pred is not None and last) else None
            score = num_or_none(o.output.score) if o.output is not None else None
            rec = FlightRecord(
                frame_index=o.frame_index,
                t_capture_s=round(pipe.world_s(o.t_capture_s), 9),
                t_start_s=round(pipe.world_s(o.t_start_s), 9),
                t_done_s=round(pipe.world_s(o.t_done_s), 9),
                box_xywh=box if (box is not None and box[2] >= 0 and box[3] >= 0) else None,
                score=score,
                status=self.supervisor.state.value,
                valid=o.valid,
                reason=o.reason,
                predictions=self._forecasts(o) if o.valid else [],
                predictor_latency_s=round(o.predictor_latency_s, 9),
                pred_frame=pred_frame if last else None,
                pred_box_xywh=pbox,
                pred_source=pred.source.value if (pred is not None and last) else None,
                commands=self._pending_cmds if last else [],
                vehicle=vehicle,
                gimbal=gimbal,
                gt_xywh=gt,
                gt_pred_xywh=gtp,
                cle_px=cle_px(box, gt),
                cle_pred_px=cle_px(pbox, gtp),
                clock_offset_s=round(offset, 9),
            )
            if self.log_writer is not None:
                try:
                    self.log_writer.write(rec)
                except ValueError as exc:  # a non-finite value slipped into a record: say which
                    self.stats.log_errors += 1
                    log.error("flight-log record for frame %d not written: %s", o.frame_index, exc)
                    continue
            self.stats.records += 1
        self._pending_cmds = []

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


def run_realtime(companion: Companion, stop: threading.Event, duration_s: float | None = None) -> None:
    """Step at ``control.loop_hz`` on the companion's (wall) clock until ``stop`` or ``duration_s``."""
    clock = companion.clock
    period = 1.0 / companion.config.control.loop_hz
    t0 = clock.now_s()
    t_next = t0
    while not stop.is_set():
        companion.step()
        if companion.source.exhausted():
            log.info("camera source exhausted: stopping")
            return
        t_next += period
        now = clock.now_s()
        if duration_s is not None and now - t0 >= duration_s:
            return
        if t_next < now:
            t_next = now
        clock.wait_until(t_next, timeout_s=period * 2)


# ----- construction from configuration ------------------------------------------------------------------
def load_tracker(name: str, checkpoint: str | None = None):
    """A tracker by registry id (and weights file), through :func:`pvtpp.load_tracker`."""
    import pvtpp

    return pvtpp.load_tracker(name, checkpoint=checkpoint)


def load_predictor(name: str, checkpoint: str | None = None, fps: float = 30.0):
    """A predictor by registry id, with an optional checkpoint, through :func:`pvtpp.load_predictor`."""
    import pvtpp

    if checkpoint:
        return pvtpp.load_predictor(name, checkpoint=checkpoint, fps=fps)
    return pvtpp.load_predictor(name, fps=fps)


def build_companion(config: CompanionConfig, clock: Clock) -> Companion:
    """Open everything the configuration names (camera, vehicle, GCS, log) and wire it up.

    The tracker, predictor and latency model are resolved first, so a bad id fails before any
    socket or session is opened; if opening a later part fails, the parts already open are closed.
    """
    from companion.sources import open_source

    lockstep = config.lockstep.enabled
    problem = lockstep_problem(config)  # a config changed after it was built skips __post_init__
    if problem is not None:
        raise ValueError(problem)
    t = config.tracking
    latency = resolve_latency(t.latency, t.seed)
    if lockstep and latency is None:
        raise ValueError(
            "lockstep needs an emulated latency: set tracking.latency (e.g. 45ms or a profile id)"
        )
    tracker = load_tracker(t.tracker, t.tracker_checkpoint)
    predictor = load_predictor(t.predictor, t.predictor_checkpoint, t.fps)
    opened: list[Any] = []
    try:
        session = None
        gt = None
        src_kwargs: dict[str, Any] = {}
        if config.camera.url.startswith("zenoh:"):
            import zenoh

            from companion.sources.zenoh_stream import parse_zenoh_url
            from companion.wire import keys, zenoh_config

            zu = parse_zenoh_url(config.camera.url, config.namespace)
            cfg = zenoh_config(listen=[zu.endpoint]) if zu.listen else zenoh_config(connect=[zu.endpoint])
            session = zenoh.open(cfg)
            opened.append(session)
            stamp = "sender" if lockstep else config.camera.stamp
            src_kwargs = {"stamp": stamp, "session": session, "namespace": config.namespace}
            if config.log.ground_truth:
                from companion.groundtruth import GroundTruthFeed

                gt = GroundTruthFeed(session, keys(config.namespace).ground_truth)
        source = open_source(config.camera.url, clock, **src_kwargs)
        opened.append(source)
        pipeline = TrackingPipeline(
            tracker,
            predictor,
            clock,
            latency=latency,
            predictor_latency_s=t.predictor_latency_ms / 1000.0,
            min_score=t.min_score,
            search_hint=t.search_hint,
            emulate_predictor_cost=not t.predictor.startswith("none"),
            # none: the plain latest box (unless the ablation asks for it held in the world frame)
            ego_motion=t.ego_motion and (t.ego_motion_for_none or not t.predictor.startswith("none")),
        )
        vehicle = open_vehicle(config.vehicle, clock)
        opened.append(vehicle)
        camera = None
        if config.gcs.enabled:
            camera = CameraComponent(
                config.gcs.url,
                shared_link=vehicle if config.gcs.url == "vehicle" else None,
                system_id=config.vehicle.system_id,
                component_id=config.gcs.component_id,
                camera_device_id=config.gcs.camera_device_id,
                status_interval_s=config.gcs.status_interval_s,
            )
            opened.append(camera)
        from pvtpp.config import to_dict

        writer = FlightLogWriter(
            config.log.path,
            {"config": to_dict(config), "clock": type(clock).__name__, "predictor": t.predictor},
            video="flight",
            tracker=t.tracker,
            fps=t.fps,
            fsync=config.log.fsync,
        )
    except BaseException:
        for part in reversed(opened):
            try:
                part.close()
            except Exception as exc:  # already failing: report and go on closing
                log.warning("closing %s after a start-up failure: %s", type(part).__name__, exc)
        raise
    return Companion(config, clock, source, pipeline, vehicle, camera, writer, gt, session=session)


def open_vehicle(vc: VehicleConfig, clock: Clock) -> VehicleLink:
    if vc.backend == "mavsdk":
        from companion.vehicle.mavsdk_link import MavsdkVehicleLink

        return MavsdkVehicleLink(
            vc.url,
            clock,
            system_id=vc.system_id,
            component_id=vc.component_id,
            follow_system_id=vc.follow_target.system_id if vc.follow_target.enabled else None,
        )
    from companion.vehicle.mavlink import MavlinkVehicleLink

    return MavlinkVehicleLink(
        vc.url,
        system_id=vc.system_id,
        component_id=vc.component_id,
        autopilot=vc.autopilot,
        stream_before_mode=vc.stream_before_mode,
        follow_system_id=vc.follow_target.system_id if vc.follow_target.enabled else None,
    )
