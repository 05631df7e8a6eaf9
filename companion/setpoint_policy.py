"""What the companion sends the vehicle each control period, given the tracking state.

:class:`SetpointPolicy` decides between holding (zero velocity, gimbal held) after a stop or a
loss, following (gimbal and body-velocity setpoints from the predicted box at the time the
setpoint takes effect, ``now + tracking.actuation_delay_s``), holding at the geofence (zero
velocity, the gimbal keeps the target in view) and sending nothing (no heartbeat from the
autopilot, or idle). Limits come last (:class:`~companion.safety.Limiter`); a setpoint with a
non-finite value is dropped (counted) instead of sent. It engages the control mode only while a
tracking session is active, and sends FOLLOW_TARGET when configured.

While the target is searched for after LOST (``tracking.reacquire``) the vehicle holds, or, with
``control.while_searching: predicted``, the gimbal and the follower are steered onto the world-frame
target's predicted position (:meth:`~companion.target_state.TargetTracker.predict_through_gap`,
drawn in the newest frame's camera) as they are onto a forecast while following; without such an
estimate it holds. The same prediction, through the gap, is what the gimbal's ``coast_slew``
servos on while COASTING.

When the autopilot's heartbeat is lost (``heartbeat_ok`` turns False) one hold goes out at once
(zero velocity, gimbal held: a link that only lost its downlink still stops the vehicle), then
nothing; when it is back, following resumes from rest (:meth:`SetpointPolicy.resume`: the
acceleration limit ramps up from the hold, the control laws start afresh).

The control laws themselves are :mod:`companion.control`'s, the limits and the fence
:mod:`companion.safety`'s. Every command is handed to ``record`` as it is sent
(:class:`~companion.flight_records.LoggedCommand`; the owner writes it to the flight log at once).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence

from companion.config import CompanionConfig
from companion.control import (
    GimbalController,
    GimbalSetpoint,
    TargetEstimate,
    VehicleFollower,
    VelocitySetpoint,
)
from companion.egomotion import CameraPose
from companion.flight_records import LoggedCommand
from companion.pipeline import Observation, TrackingPipeline
from companion.pose import camera_intrinsics, gimbal_state, vehicle_kinematics
from companion.safety import (
    FenceCheck,
    Geofence,
    Limiter,
    Supervisor,
    TrackState,
    VehicleKinematics,
    all_finite,
)
from companion.sources.base import Frame
from companion.stats import CompanionStats
from companion.target_state import TargetTracker, WorldTarget, project_to_image
from companion.vehicle.base import FollowTargetFix, LinkError, VehicleLink
from companion.wire import CameraIntrinsics, FrameHeader
from pvtpp.geo import geodetic_from_ne
from pvtpp.types import Box

log = logging.getLogger(__name__)

__all__ = ["SetpointPolicy"]


class SetpointPolicy:
    """The control and geofence policy of one companion (see the module docstring).

    ``say`` sends a short status text to the GCS (the camera component's STATUSTEXT); ``record``
    takes each command as it is sent (the flight log).
    """

    def __init__(
        self,
        config: CompanionConfig,
        vehicle: VehicleLink,
        pipeline: TrackingPipeline,
        supervisor: Supervisor,
        stats: CompanionStats,
        say: Callable[[str], None],
        record: Callable[[LoggedCommand], None] | None = None,
    ) -> None:
        self.config = config
        self.vehicle = vehicle
        self.pipeline = pipeline
        self.supervisor = supervisor
        self.stats = stats
        self.say = say
        self.gimbal_ctrl = GimbalController(config.control.gimbal)
        self.follower = VehicleFollower(config.control.follow)
        self.target = TargetTracker(config.control.target_state)
        # the world-frame estimate's only readers: with both off it is not kept (no cost per frame)
        self.uses_world_target = (
            config.control.follow.feed_forward == "world"
            or config.control.gimbal.coast_slew
            or config.control.while_searching == "predicted"
            or config.tracking.reacquire.around == "predicted"
        )
        if self.uses_world_target and pipeline.reacquire is not None:
            pipeline.reacquire.around_source = self.predicted_box_in
        self.searching_steered = False  # the last control period steered a search (not a hold)
        self.limiter = Limiter(config.safety.limits)
        self.geofence = Geofence(config.safety.limits)
        self.period_s = 1.0 / config.control.rate_hz
        self.fence_hold = False  # the fence was breached: holding, not following, until a new track
        self.commanding = False  # the vehicle has been commanded since the last track start
        self._gimbal_taken = False
        self._t_next_follow: float | None = None
        self.record = record
        self._heartbeat_ok = False  # the last control period's heartbeat state

    # ----- the owner's hooks ---------------------------------------------------------------------------
    def new_track(self) -> None:
        """A track started: the fence is checked again, the control laws start from rest."""
        self.fence_hold = False  # checked again at the next control period
        self.gimbal_ctrl.reset()
        self.follower.reset()
        self.target.reset()

    def observe(self, frames: Sequence[Frame], observations: Sequence[Observation]) -> None:
        """What arrived this step: the frames' headers and the valid tracker boxes feed the
        world-frame target estimate (:mod:`companion.target_state`), when a control law reads it."""
        if not self.uses_world_target:
            return
        for f in frames:
            self.target.note_frame(f.header)
        for o in observations:
            if o.valid and o.box is not None:
                self.target.observe(o.frame_index, o.box)

    def resume(self) -> None:
        """Following resumes after a hold (frames or heartbeat back): the control laws start from
        rest and the limiter from the zero setpoint (from the last setpoint after a steered search:
        the vehicle was not held); a geofence hold stays until a new track."""
        self.gimbal_ctrl.reset()
        self.follower.reset()
        if not self.searching_steered:
            self.limiter.reset(VelocitySetpoint.zero())
        self.searching_steered = False

    def hold(self, now_s: float, newest: Frame | None) -> None:
        """Zero velocity and the gimbal held, at once (not at the next control period)."""
        zero = VelocitySetpoint.zero()
        self.limiter.reset(zero)
        self._send(zero, self._hold_gimbal(newest), now_s)

    def fence_check(self, newest: Frame | None, kin: VehicleKinematics | None = None) -> FenceCheck | None:
        """The vehicle's offset from the geofence centre (home by default), or None if unknown."""
        st = self.vehicle.state
        kin = kin if kin is not None else vehicle_kinematics(st, newest)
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

    # ----- one control period ----------------------------------------------------------------------------
    def link_lost(self, now_s: float, newest: Frame | None) -> None:
        """The heartbeat watchdog fired: one hold at once if the vehicle was being commanded."""
        if self.commanding:
            self.hold(now_s, newest)
            self.stats.link_loss_holds += 1

    def control(self, now_s: float, heartbeat_ok: bool, newest: Frame | None) -> None:
        was_ok, self._heartbeat_ok = self._heartbeat_ok, heartbeat_ok
        if not heartbeat_ok:
            if self.commanding or self.supervisor.state != TrackState.IDLE:
                self.stats.suppressed_no_heartbeat += 1
            return
        if not was_ok and self.commanding:
            self.resume()
        state = self.supervisor.state
        t_eff = now_s + self.config.tracking.actuation_delay_s
        if state == TrackState.LOST and self._steer_search(now_s, t_eff, newest):
            return
        self.searching_steered = False
        if state in (TrackState.LOST,) or (state == TrackState.IDLE and self.commanding):
            self.hold(now_s, newest)
            return
        if not self.supervisor.following:
            return
        p = self.pipeline.predict_at(t_eff)
        p2 = self.pipeline.predict_at(t_eff + self.config.control.gimbal.ff_dt_s)
        intr = camera_intrinsics(newest, self.config.camera.hfov_deg)
        if p is None or intr is None:
            self.stats.suppressed_non_finite += 1
            return
        box, box2 = p.box, p2.box if p2 is not None else None
        world = self.target.predict(t_eff) if self.uses_world_target else None
        fc = self.config.control.follow
        target_v = (
            (world.v_north_m_s, world.v_east_m_s)
            if world is not None and world.fixes >= fc.world_min_fixes
            else None
        )
        stabilised = self.pipeline.stabilised
        through = self.target.predict_through_gap(t_eff) if self.config.control.gimbal.coast_slew else None
        if state == TrackState.COASTING and through is not None and through.fixes >= fc.world_min_fixes:
            wb = self._world_box(t_eff, box, newest)
            if wb is not None:
                target_v = (through.v_north_m_s, through.v_east_m_s)
                box, box2 = wb, self._world_box(t_eff + self.config.control.gimbal.ff_dt_s, box, newest)
                stabilised = True  # both drawn for the newest frame's camera, as a stabilised forecast
                self.stats.coast_slews += 1
        self._steer(now_s, box, box2, stabilised, target_v, intr, newest)

    def _steer_search(self, now_s: float, t_eff: float, newest: Frame | None) -> bool:
        """While searching after LOST with ``while_searching: predicted``: steer onto the predicted
        target (True), or not (False: the caller holds)."""
        if self.config.control.while_searching != "predicted" or not self.pipeline.searching:
            return False
        h = newest.header if newest is not None else None
        near = self._through_gap(t_eff, h)
        intr = camera_intrinsics(newest, self.config.camera.hfov_deg)
        if near is None or intr is None:
            return False
        world, box = near
        later = self._through_gap(t_eff + self.config.control.gimbal.ff_dt_s, h)
        self.searching_steered = True
        self.stats.search_steers += 1
        box2 = later[1] if later is not None else None
        self._steer(now_s, box, box2, True, (world.v_north_m_s, world.v_east_m_s), intr, newest)
        return True

    def _through_gap(self, t_s: float, header: FrameHeader | None) -> tuple[WorldTarget, Box] | None:
        """The world-frame target predicted through the gap to ``t_s`` and its box drawn in the
        camera of ``header`` (None: no estimate, no header, or not drawable)."""
        world = self.target.predict_through_gap(t_s)
        if world is None or header is None:
            return None
        box = self.target.drawn(world, header)
        return None if box is None else (world, box)

    def predicted_box_in(self, frame: Frame) -> Box | None:
        """The world-frame target predicted for ``frame``'s exposure, drawn in its camera (the
        re-detection's search box with ``tracking.reacquire.around: predicted``)."""
        near = self._through_gap(frame.t_capture_s, frame.header)
        return None if near is None else near[1]

    def _steer(
        self,
        now_s: float,
        box: Box,
        box2: Box | None,
        stabilised: bool,
        target_v: tuple[float, float] | None,
        intr: CameraIntrinsics,
        newest: Frame | None,
    ) -> None:
        """Gimbal and follower onto ``box`` (``box2``: ``ff_dt_s`` later), fence and limits, sent."""
        st = self.vehicle.state
        g = gimbal_state(newest, st)
        # a stabilised forecast moves with the target's world angular rate; the gimbal's angles are
        # body-relative, so the body's own commanded turn is taken off it (a raw-image forecast's
        # motion is already relative to the camera)
        prev = self.limiter.previous
        body_yaw_rate = prev.yaw_rate_rad_s if prev is not None and stabilised else 0.0
        gsp = self.gimbal_ctrl.update(box, box2, intr, g, self.period_s, body_yaw_rate)
        kin = vehicle_kinematics(st, newest)
        fence = self.fence_check(newest, kin)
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
            self.say(f"geofence: {fence.distance_m:.0f} m from {fence.centre}, holding"[:50])
        if self.fence_hold:
            # hold position (zero velocity, no FOLLOW_TARGET); the gimbal keeps the target in view
            zero = VelocitySetpoint.zero()
            self.limiter.reset(zero)
            self._send(zero, gsp, now_s)
            return
        height = -kin.down_m if kin is not None else math.nan
        est = self.follower.estimate(
            box, intr, g, height, st.pitch_deg if math.isfinite(st.pitch_deg) else 0.0
        )
        v_ne = (st.vn_m_s, st.ve_m_s) if all_finite((st.vn_m_s, st.ve_m_s)) else None
        fsp = self.follower.update(est, now_s, v_ne, kin.yaw_rad if kin is not None else None, target_v)
        vsp = self.limiter.apply(fsp, kin, self.period_s, fence)
        if self._send(vsp, gsp, now_s):
            self._maybe_follow_target(est, kin, now_s)

    def _world_box(self, t_s: float, like: Box, newest: Frame | None) -> Box | None:
        """The world-frame target at ``t_s`` (through the gap) drawn in the newest frame's camera
        (``like``'s size)."""
        world = self.target.predict_through_gap(t_s)
        h = newest.header if newest is not None else None
        pose = CameraPose.from_header(h) if h is not None else None
        if world is None or h is None or pose is None:
            return None
        uv = project_to_image(
            world.north_m,
            world.east_m,
            (h.vehicle_north_m, h.vehicle_east_m, h.vehicle_down_m),
            pose,
            h.fx_px,
            h.fy_px,
            h.cx_px,
            h.cy_px,
        )
        return None if uv is None else Box.from_center((uv[0], uv[1], like.w_px, like.h_px))

    # ----- sending ---------------------------------------------------------------------------------------
    def _log(self, now_s: float, kind: str, values: tuple[float, ...]) -> None:
        if self.record is not None:
            self.record(LoggedCommand(now_s, kind, tuple(values)))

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
                self._log(now_s, "velocity_body", vsp.values())
            if gsp is not None:
                self.vehicle.send_gimbal(gsp, now_s)
                self.stats.gimbal_sent += 1
                self._log(now_s, f"gimbal_{gsp.mode}", gsp.used_values())
        except LinkError as exc:  # the link's own guard; should not happen after the check above
            log.error("setpoint not sent: %s", exc)
            return False
        self.commanding = True
        # only an active tracking session asks for the control mode; holding after a stop or a
        # loss streams zero setpoints in whatever mode the autopilot is in (a GCS may have landed it)
        if self.config.vehicle.engage and self.supervisor.state in (TrackState.ACTIVE, TrackState.COASTING):
            self.vehicle.engage(now_s)
        return True

    def _hold_gimbal(self, newest: Frame | None) -> GimbalSetpoint:
        g = gimbal_state(newest, self.vehicle.state)
        if self.config.control.gimbal.mode == "angle":
            return GimbalSetpoint(
                "angle", pitch_rad=math.radians(g.pitch_deg), yaw_rad=math.radians(g.yaw_deg)
            )
        return GimbalSetpoint("rate")

    def _maybe_follow_target(
        self, est: TargetEstimate | None, kin: VehicleKinematics | None, now_s: float
    ) -> None:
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
        lat, lon = geodetic_from_ne(st.lat_deg, st.lon_deg, dn, de)
        alt = st.alt_amsl_m + kin.down_m  # the ground under the vehicle (flat ground)
        fix = FollowTargetFix(lat, lon, alt)
        try:
            self.vehicle.send_follow_target(fix, now_s)
        except LinkError as exc:
            log.warning("FOLLOW_TARGET not sent: %s", exc)
            return
        self.stats.follow_target_sent += 1
        self._log(now_s, "follow_target", (lat, lon, alt))
        self._t_next_follow = (self._t_next_follow or now_s) + 1.0 / ft.rate_hz
