"""A simulated multirotor autopilot: flight modes, arming, takeoff/land/hold, follow and failsafes.

The modes choose position / velocity / yaw setpoints every physics step; the control cascade
(:mod:`flight_sim.cascade`) turns them into rotor thrusts for
:class:`flight_sim.dynamics.MultirotorDynamics`. How the vehicle presents itself and where PX4 and
ArduPilot behave differently is the :class:`flight_sim.profiles.AutopilotProfile`'s business.

The autopilot reads time only from the ``t_ns`` of the states it is given.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from enum import Enum

from companion.mavlink_ids import MAV_RESULT_DENIED, MAV_RESULT_TEMPORARILY_REJECTED
from flight_sim.cascade import ControlCascade
from flight_sim.dynamics import AirframeParams, RotorCommand, VehicleState
from flight_sim.profiles import AutopilotProfile, FlightMode, SetpointLoss, profile

__all__ = [
    "Autopilot",
    "AutopilotLimits",
    "AutopilotProfile",
    "CommandRejected",
    "FlightMode",
    "Setpoint",
    "SetpointFrame",
    "TargetFix",
    "profile",
]

log = logging.getLogger(__name__)


class CommandRejected(Exception):
    """A request the autopilot refuses; ``result`` is the MAV_RESULT to acknowledge with."""

    def __init__(self, message: str, result: int = MAV_RESULT_DENIED) -> None:
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class AutopilotLimits:
    max_speed_xy_m_s: float = 12.0  # MPC_XY_VEL_MAX / WPNAV_SPEED
    max_speed_up_m_s: float = 3.0
    max_speed_down_m_s: float = 1.5
    max_tilt_deg: float = 35.0
    max_yaw_rate_deg_s: float = 90.0
    takeoff_alt_m: float = 2.5  # MIS_TAKEOFF_ALT
    takeoff_speed_m_s: float = 1.5
    land_speed_m_s: float = 0.7  # MPC_LAND_SPEED / LAND_SPEED
    #: a landing descends at max_speed_down_m_s above this height over home and slows to the land
    #: speed under it (MPC_LAND_ALT1 / ArduPilot LAND_ALT_LOW)
    land_alt1_m: float = 10.0
    #: PX4 only: the land speed from this height down, linear between it and land_alt1_m (MPC_LAND_ALT2)
    land_alt2_m: float = 5.0
    rtl_alt_m: float = 15.0
    follow_distance_m: float = 8.0  # PX4 FLW_TGT_DST: behind the target
    follow_height_m: float = 8.0  # PX4 FLW_TGT_HT: above the target
    #: ArduPilot FOLL_OFS_X/Y/Z (NED, m); all zero = keep the offset found when FOLLOW starts
    follow_offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    follow_timeout_s: float = 3.0


@dataclass(frozen=True)
class TargetFix:
    """A FOLLOW_TARGET report resolved to local NED (velocity None when the sender gave none)."""

    t_ns: int
    north_m: float
    east_m: float
    down_m: float
    velocity_ned_m_s: tuple[float, float, float] | None = None


class SetpointFrame(Enum):
    LOCAL_NED = 1
    LOCAL_OFFSET_NED = 7
    BODY_NED = 8
    BODY_OFFSET_NED = 9


@dataclass(frozen=True)
class Setpoint:
    """A guidance setpoint already resolved to the local NED frame (None = not controlled)."""

    t_ns: int
    position_ned_m: tuple[float, float, float] | None = None
    velocity_ned_m_s: tuple[float, float, float] | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None


class Autopilot:
    """Mode logic + control cascade for one vehicle."""

    def __init__(
        self,
        profile_name: str = "px4",
        *,
        airframe: AirframeParams | None = None,
        limits: AutopilotLimits | None = None,
        home_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        self.profile = profile(profile_name)
        self.airframe = airframe or AirframeParams()
        self.limits = limits or AutopilotLimits()
        self.cascade = ControlCascade(self.airframe)
        self.home_ned_m = home_ned_m
        self.armed = False
        self.mode = FlightMode.HOLD  # both stacks boot into a position-holding mode here
        self.setpoint: Setpoint | None = None
        self.last_setpoint_ns: int | None = None
        self.setpoints_received = 0
        self.setpoints_rejected = 0
        self._hold_ned: tuple[float, float, float] | None = None
        self._hold_yaw: float | None = None
        self._target_down: float = 0.0
        self._state: VehicleState | None = None
        self._landed_since_ns: int | None = None
        self._airborne = False
        self.events: list[str] = []  # human-readable notices (sent as STATUSTEXT by the server)
        self.target_fix: TargetFix | None = None
        self._follow_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._rtl_phase = 0  # 0 climb, 1 return, 2 land
        self._rtl_down = 0.0
        self._guided_takeoff = False
        self._last_t_ns: int | None = None

    # ------------------------------------------------------------------ status
    @property
    def custom_mode(self) -> int:
        return self.profile.custom_mode(self.mode)

    @property
    def in_air(self) -> bool:
        return self._airborne

    @property
    def landing(self) -> bool:
        """In a landing descent: LAND, or the final descent of RTL."""
        return self.mode is FlightMode.LAND or (self.mode is FlightMode.RTL and self._rtl_phase == 2)

    def _land_descent_m_s(self, state: VehicleState) -> float:
        """How fast a landing descends at the vehicle's height over home (the profile's rule)."""
        lim = self.limits
        return self.profile.land_descent_m_s(
            self.home_ned_m[2] - state.down_m,
            lim.land_speed_m_s,
            lim.max_speed_down_m_s,
            lim.land_alt1_m,
            lim.land_alt2_m,
        )

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE: ON_GROUND 1, IN_AIR 2, TAKEOFF 3, LANDING 4."""
        if not self._airborne:
            return 3 if self.armed and self.mode is FlightMode.TAKEOFF else 1
        if self.landing:
            return 4
        if self.mode is FlightMode.TAKEOFF:
            return 3
        return 2

    def start_airborne(self, state: VehicleState) -> None:
        """For scenarios that start in the air: armed and holding where the vehicle is."""
        self.armed = True
        self._airborne = True
        self._enter_hold(state)

    # ------------------------------------------------------------------ commands
    def arm(self, state: VehicleState) -> None:
        if self.armed:
            return
        if not state.on_ground:
            raise CommandRejected("arming refused: vehicle is not on the ground")
        self.armed = True
        self._landed_since_ns = state.t_ns
        self.cascade.reset()
        if self.mode not in (FlightMode.OFFBOARD, FlightMode.POSCTL):
            self.mode = FlightMode.HOLD
        self._hold_ned = (state.north_m, state.east_m, state.down_m)
        self._hold_yaw = state.yaw_rad
        self.events.append("Armed")

    def disarm(self, state: VehicleState, force: bool = False) -> None:
        if not self.armed:
            return
        if self._airborne and not force:
            raise CommandRejected("disarming refused: vehicle is in the air (use force)")
        self.armed = False
        self._airborne = False
        self.events.append("Disarmed")

    def takeoff(self, state: VehicleState, rel_alt_m: float | None) -> None:
        if not self.armed:
            raise CommandRejected("takeoff refused: not armed")
        if self.profile.takeoff_needs_guided and self.mode is not FlightMode.OFFBOARD:
            raise CommandRejected("takeoff refused: switch to GUIDED first")
        alt = self.limits.takeoff_alt_m if rel_alt_m is None else rel_alt_m
        if not math.isfinite(alt) or not 0.5 <= alt <= 500.0:
            raise CommandRejected(f"takeoff refused: altitude {alt!r} m out of range 0.5..500")
        self._target_down = self.home_ned_m[2] - alt
        self._hold_ned = (state.north_m, state.east_m, self._target_down)
        self._hold_yaw = state.yaw_rad
        self.cascade.reset()
        if self.profile.takeoff_needs_guided:
            self.setpoint = Setpoint(state.t_ns, position_ned_m=self._hold_ned, yaw_rad=state.yaw_rad)
            self.last_setpoint_ns = state.t_ns
            self._guided_takeoff = True
        self.mode = FlightMode.TAKEOFF if not self.profile.takeoff_needs_guided else FlightMode.OFFBOARD
        self._airborne = True
        self.events.append(f"Takeoff to {alt:.1f} m")

    def land(self, state: VehicleState) -> None:
        if not self.armed:
            raise CommandRejected("land refused: not armed")
        self.mode = FlightMode.LAND
        self._hold_ned = (state.north_m, state.east_m, state.down_m)
        self._hold_yaw = state.yaw_rad
        self.events.append("Landing")

    def set_mode(self, mode: FlightMode, state: VehicleState) -> None:
        if mode is FlightMode.OFFBOARD and self.profile.offboard_needs_stream:
            fresh = (
                self.last_setpoint_ns is not None
                and state.t_ns - self.last_setpoint_ns <= self.profile.setpoint_timeout_s * 1e9
            )
            if not fresh:
                raise CommandRejected(
                    "OFFBOARD refused: no setpoint stream (send setpoints first)",
                    MAV_RESULT_TEMPORARILY_REJECTED,
                )
        if mode is FlightMode.TAKEOFF:
            self.takeoff(state, None)
            return
        if mode is FlightMode.LAND:
            self.land(state)
            return
        if mode is FlightMode.RTL:
            if not self._airborne:
                raise CommandRejected("RTL refused: vehicle is on the ground")
            self._rtl_phase = 0
        if mode is FlightMode.FOLLOW:
            if not self._airborne:
                raise CommandRejected("FOLLOW refused: take off first")
            fix = self.target_fix
            if fix is None or state.t_ns - fix.t_ns > self.limits.follow_timeout_s * 1e9:
                raise CommandRejected(
                    "FOLLOW refused: no recent FOLLOW_TARGET", MAV_RESULT_TEMPORARILY_REJECTED
                )
            self._follow_offset = self.profile.follow_offset_at_start(
                self.limits.follow_offset_ned_m,
                (state.north_m, state.east_m, state.down_m),
                (fix.north_m, fix.east_m, fix.down_m),
            )
            self._enter_hold(state, keep_mode=True)
        if mode in (FlightMode.HOLD, FlightMode.BRAKE, FlightMode.POSCTL) or (
            mode is FlightMode.OFFBOARD and self.setpoint is None
        ):
            self._enter_hold(state, keep_mode=True)
        self.mode = mode
        self.events.append(f"Mode {mode.name}")

    def set_max_speed(self, speed_m_s: float) -> None:
        if not math.isfinite(speed_m_s) or not 0.1 <= speed_m_s <= 30.0:
            raise CommandRejected(f"speed {speed_m_s!r} m/s out of range 0.1..30")
        self.limits = replace(self.limits, max_speed_xy_m_s=float(speed_m_s))

    def reposition(self, state: VehicleState, north_m: float, east_m: float, down_m: float) -> None:
        if not self._airborne:
            raise CommandRejected("reposition refused: vehicle is on the ground")
        self._hold_ned = (north_m, east_m, down_m)
        self.mode = FlightMode.HOLD

    def submit_target_fix(self, fix: TargetFix) -> None:
        """A FOLLOW_TARGET report (already validated and in local NED)."""
        self.target_fix = fix

    def _follow_setpoint(self, state: VehicleState):
        """(position, velocity feed-forward, yaw) for FOLLOW, or None to hold when the target is stale."""
        fix = self.target_fix
        lim = self.limits
        if fix is None or state.t_ns - fix.t_ns > lim.follow_timeout_s * 1e9:
            return None
        dt = (state.t_ns - fix.t_ns) / 1e9
        vel = fix.velocity_ned_m_s or (0.0, 0.0, 0.0)
        tn, te, td = fix.north_m + vel[0] * dt, fix.east_m + vel[1] * dt, fix.down_m + vel[2] * dt
        pos = self.profile.follow_position(
            (tn, te, td),
            vel,
            (state.north_m, state.east_m),
            lim.follow_distance_m,
            lim.follow_height_m,
            self._follow_offset,
        )
        yaw = math.atan2(te - state.east_m, tn - state.north_m)
        if math.hypot(te - state.east_m, tn - state.north_m) < 1.0:
            yaw = state.yaw_rad
        return pos, (vel[0], vel[1], 0.0), yaw

    def submit_setpoint(self, sp: Setpoint) -> None:
        """A validated setpoint (already in local NED) from SET_POSITION_TARGET_LOCAL_NED."""
        self.setpoint = sp
        self.last_setpoint_ns = sp.t_ns
        self.setpoints_received += 1

    def _enter_hold(self, state: VehicleState, keep_mode: bool = False) -> None:
        self._hold_ned = (state.north_m, state.east_m, state.down_m)
        self._hold_yaw = state.yaw_rad
        if not keep_mode:
            self.mode = FlightMode.HOLD

    # ------------------------------------------------------------------ control
    def update(self, state: VehicleState) -> RotorCommand:
        """One control step at ``state.t_ns``: returns the rotor thrusts for the next physics step."""
        self._state = state
        lim = self.limits
        dt = 1.0 / 300.0 if self._last_t_ns is None else max(1e-6, (state.t_ns - self._last_t_ns) / 1e9)
        self._last_t_ns = state.t_ns
        if not self.armed:
            self.cascade.reset()
            return RotorCommand((0.0, 0.0, 0.0, 0.0))

        # setpoint timeout (failsafe)
        if self.mode is FlightMode.OFFBOARD and self.last_setpoint_ns is not None:
            silent_s = (state.t_ns - self.last_setpoint_ns) / 1e9
            if silent_s > self.profile.setpoint_timeout_s:
                if self.profile.setpoint_loss is SetpointLoss.HOLD:
                    self.events.append("Offboard setpoints lost: holding position")
                    self._enter_hold(state)
                elif self.setpoint is not None and self.setpoint.velocity_ned_m_s is not None:
                    self.events.append("Guided velocity timeout: stopping")
                    self._hold_ned = (state.north_m, state.east_m, state.down_m)
                    self._hold_yaw = state.yaw_rad
                    self.setpoint = Setpoint(state.t_ns, position_ned_m=self._hold_ned, yaw_rad=state.yaw_rad)

        pos_sp: tuple[float, float, float] | None = None
        vel_ff = (0.0, 0.0, 0.0)
        vel_sp: list[float] | None = None
        yaw_sp: float | None = self._hold_yaw
        yaw_rate_sp: float | None = None
        mode = self.mode

        if mode is FlightMode.OFFBOARD and self.setpoint is not None:
            sp = self.setpoint
            if sp.position_ned_m is not None:
                pos_sp = sp.position_ned_m
                if sp.velocity_ned_m_s is not None:
                    vel_ff = sp.velocity_ned_m_s
            elif sp.velocity_ned_m_s is not None:
                vel_sp = list(sp.velocity_ned_m_s)
            if sp.yaw_rate_rad_s is not None:
                yaw_rate_sp = sp.yaw_rate_rad_s
                yaw_sp = None
            elif sp.yaw_rad is not None:
                yaw_sp = sp.yaw_rad
            else:
                yaw_sp = None
                yaw_rate_sp = 0.0
            if self._guided_takeoff and pos_sp is not None and abs(state.down_m - pos_sp[2]) < 0.3:
                self._guided_takeoff = False
        elif mode is FlightMode.TAKEOFF:
            pos_sp = self._hold_ned
            if abs(state.down_m - self._target_down) < 0.2:
                self.mode = FlightMode.HOLD
                self.events.append("Takeoff complete")
        elif mode is FlightMode.LAND:
            h = self._hold_ned or (state.north_m, state.east_m, state.down_m)
            pos_sp = (h[0], h[1], state.down_m)
            vel_ff = (0.0, 0.0, self._land_descent_m_s(state))
        elif mode is FlightMode.RTL:
            hn, he, hd = self.home_ned_m
            rtl_down = min(state.down_m, hd - lim.rtl_alt_m)
            if self._rtl_phase == 0:
                pos_sp = (state.north_m, state.east_m, rtl_down)
                self._rtl_down = rtl_down
                self._rtl_phase = 1
            if self._rtl_phase == 1:
                pos_sp = (hn, he, self._rtl_down)
                if math.hypot(state.north_m - hn, state.east_m - he) < 0.5:
                    self._rtl_phase = 2
            if self._rtl_phase == 2:
                pos_sp = (hn, he, state.down_m)
                vel_ff = (0.0, 0.0, self._land_descent_m_s(state))
        elif mode is FlightMode.FOLLOW:
            follow = self._follow_setpoint(state)
            if follow is None:
                pos_sp = self._hold_ned
            else:
                pos_sp, vel_ff, yaw_sp = follow
                self._hold_ned = (state.north_m, state.east_m, state.down_m)
                self._hold_yaw = state.yaw_rad
        else:  # HOLD / POSCTL / OFFBOARD without a setpoint
            pos_sp = self._hold_ned

        if not self._airborne:
            # armed on the ground: spin at idle until something asks to climb
            climbing = (pos_sp is not None and pos_sp[2] < state.down_m - 0.3) or (
                vel_sp is not None and vel_sp[2] < -0.1
            )
            if not climbing:
                self.cascade.reset()
                if self._landed_since_ns is None:
                    self._landed_since_ns = state.t_ns
                idle = 0.05 * self.airframe.max_thrust_per_rotor_n
                return RotorCommand((idle, idle, idle, idle))
            self._airborne = True

        if vel_sp is None:
            assert pos_sp is not None
            vel_sp = self.cascade.velocity_setpoint(state, pos_sp, vel_ff)
        self.cascade.limit_velocity(vel_sp, lim)
        if mode is FlightMode.TAKEOFF:
            vel_sp[2] = max(vel_sp[2], -lim.takeoff_speed_m_s)
        if mode in (FlightMode.LAND,) or (mode is FlightMode.RTL and self._rtl_phase == 2):
            vel_sp[2] = self._land_descent_m_s(state)
        thrusts = self.cascade.thrusts(state, vel_sp, yaw_sp, yaw_rate_sp, lim, dt)

        # landing detection
        landing = mode is FlightMode.LAND or (mode is FlightMode.RTL and self._rtl_phase == 2)
        if landing and state.on_ground:
            self._airborne = False
            self.armed = False
            self.mode = FlightMode.HOLD
            self.events.append("Landed: disarmed")
            return RotorCommand((0.0, 0.0, 0.0, 0.0))
        return RotorCommand(thrusts)  # type: ignore[arg-type]
