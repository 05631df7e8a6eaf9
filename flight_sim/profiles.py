"""Autopilot profiles: how PX4 and ArduPilot differ on the wire and in flight, as data and methods.

A profile is an object (:class:`AutopilotProfile`); nothing outside this module asks which stack it is.

* ``px4``: HEARTBEAT.autopilot = MAV_AUTOPILOT_PX4, ``custom_mode = main << 16 | sub << 24``
  (OFFBOARD = main 6; AUTO.TAKEOFF/LOITER/LAND/RTL = main 4 with sub 2/3/6/5). OFFBOARD is
  accepted only while setpoints are streaming (one within ``setpoint_timeout_s``); when they
  stop for that long the vehicle falls back to AUTO.LOITER (hold). Parameters are encoded
  bytewise, takeoff altitudes are AMSL, FOLLOW flies ``FLW_TGT_DST`` behind the target's motion.
* ``ardupilot``: MAV_AUTOPILOT_ARDUPILOTMEGA, ``custom_mode`` = Copter mode number (GUIDED 4,
  LOITER 5, RTL 6, LAND 9, BRAKE 17). Takeoff needs GUIDED; a velocity setpoint that is not
  renewed for ``setpoint_timeout_s`` (GUID_TIMEOUT, 3 s) stops the vehicle, which stays in GUIDED.
  Parameters are C-cast floats in centimetres, takeoff altitudes relative to home, FOLLOW keeps
  the ``FOLL_OFS_*`` offset (or the one found when it starts) and is gated by ``FOLL_ENABLE`` /
  ``FOLL_SYSID``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Literal

__all__ = [
    "ARDUPILOT",
    "PX4",
    "AutopilotProfile",
    "FixedParam",
    "FlightMode",
    "LimitParam",
    "ParamSpec",
    "SetpointLoss",
    "StateParam",
    "profile",
]


class FlightMode(Enum):
    """Internal navigation modes (each profile maps them to its own custom_mode numbers)."""

    MANUAL = "manual"  # disarmed / idle default
    POSCTL = "posctl"
    HOLD = "hold"
    BRAKE = "brake"  # ArduPilot BRAKE (what MAVSDK's hold() asks ArduPilot for): stop and hold
    TAKEOFF = "takeoff"
    LAND = "land"
    RTL = "rtl"
    OFFBOARD = "offboard"  # PX4 OFFBOARD or ArduPilot GUIDED
    FOLLOW = "follow"  # PX4 AUTO.FOLLOW_TARGET or ArduPilot FOLLOW, driven by FOLLOW_TARGET


class SetpointLoss(Enum):
    """What the autopilot does when guidance setpoints stop for ``setpoint_timeout_s``."""

    HOLD = "hold"  # PX4: leave OFFBOARD for AUTO.LOITER
    STOP_VELOCITY = "stop-velocity"  # ArduPilot: a velocity setpoint becomes a stop; GUIDED stays


# --- parameters: what each stack calls its settings, and where the value lives


@dataclass(frozen=True)
class LimitParam:
    """A field of :class:`flight_sim.autopilot.AutopilotLimits`; wire value = field value * ``scale``."""

    name: str
    limit: str
    lo_wire: float
    hi_wire: float
    scale: float = 1.0
    index: int | None = None  # element of a tuple field (FOLL_OFS_X/Y/Z)


@dataclass(frozen=True)
class FixedParam:
    """A read-only constant (what a GCS expects to find; the simulator ignores it)."""

    name: str
    value: int


@dataclass(frozen=True)
class StateParam:
    """A value the MAVLink side keeps (or the profile itself): read-only unless it has a range."""

    name: str
    source: Literal["setpoint_timeout_s", "sysid", "follow_enabled", "follow_sysid"]
    integer: bool
    lo_wire: float = -math.inf
    hi_wire: float = math.inf


ParamSpec = LimitParam | FixedParam | StateParam


@dataclass(frozen=True)
class AutopilotProfile(ABC):
    """How one autopilot family presents the vehicle: mode numbers, parameters and its quirks."""

    name: str
    mav_autopilot: int  # HEARTBEAT.autopilot
    firmware_version: int  # AUTOPILOT_VERSION.flight_sw_version
    modes: Mapping[FlightMode, int]  # FlightMode -> custom_mode (first match wins when decoding)
    setpoint_timeout_s: float
    setpoint_loss: SetpointLoss
    offboard_needs_stream: bool
    takeoff_needs_guided: bool
    takeoff_alt_is_amsl: bool  # MAV_CMD_NAV_TAKEOFF param7: AMSL (PX4) or relative to home
    gimbal_needs_primary_control: bool
    #: PARAM_VALUE carries INT32 parameters bytewise in the float (PX4) rather than C-cast
    param_bytewise: bool
    #: FOLL_ENABLE gates FOLLOW and FOLL_SYSID picks the followed system (ArduPilot)
    follow_gated_by_params: bool
    params: tuple[ParamSpec, ...]

    def custom_mode(self, mode: FlightMode) -> int:
        return self.modes[mode]

    def mode_for(self, custom_mode: int) -> FlightMode | None:
        for m, c in self.modes.items():
            if c == custom_mode:
                return m
        return None

    @abstractmethod
    def custom_mode_from_command(self, p: Sequence[float]) -> int:
        """The custom_mode that MAV_CMD_DO_SET_MODE's params ask for; ValueError when malformed."""

    def follow_offset_at_start(
        self,
        configured_ned_m: tuple[float, float, float],
        vehicle_ned_m: tuple[float, float, float],
        target_ned_m: tuple[float, float, float],
    ) -> tuple[float, float, float]:
        """The offset from the target that FOLLOW keeps, fixed when it starts."""
        return configured_ned_m

    @abstractmethod
    def follow_position(
        self,
        target_ned_m: tuple[float, float, float],
        target_vel_ned_m_s: tuple[float, float, float],
        vehicle_ne_m: tuple[float, float],
        distance_m: float,
        height_m: float,
        offset_ned_m: tuple[float, float, float],
    ) -> tuple[float, float, float]:
        """Where FOLLOW puts the vehicle for a target at ``target_ned_m``."""

    @abstractmethod
    def land_descent_m_s(
        self, height_m: float, land_speed_m_s: float, fast_m_s: float, alt1_m: float, alt2_m: float
    ) -> float:
        """The descent speed of a landing (LAND, RTL's last leg) at ``height_m`` above home: the
        land speed near the ground, the autopilot's maximum descent speed ``fast_m_s`` higher up,
        between the heights ``alt1_m`` (above it: fast) and ``alt2_m`` (below it: the land speed)."""


class _Px4Profile(AutopilotProfile):
    def custom_mode_from_command(self, p: Sequence[float]) -> int:
        main, sub = p[1], p[2] if math.isfinite(p[2]) else 0.0
        if not (math.isfinite(main) and main == int(main) and sub == int(sub)):
            raise ValueError(f"DO_SET_MODE: bad PX4 mode {main}/{sub}")
        if int(main) == 4 and int(sub) == 0:  # AUTO without sub mode: treat as LOITER
            return _px4(4, 3)
        return (int(main) << 16) | (int(sub) << 24)

    def follow_position(
        self, target_ned_m, target_vel_ned_m_s, vehicle_ne_m, distance_m, height_m, offset_ned_m
    ):
        tn, te, td = target_ned_m
        vel = target_vel_ned_m_s
        speed = math.hypot(vel[0], vel[1])
        if speed > 0.5:
            bn, be = -vel[0] / speed, -vel[1] / speed  # behind the target's motion
        else:
            dn, de = vehicle_ne_m[0] - tn, vehicle_ne_m[1] - te
            d = math.hypot(dn, de) or 1.0
            bn, be = dn / d, de / d
        return (tn + bn * distance_m, te + be * distance_m, td - height_m)

    def land_descent_m_s(
        self, height_m: float, land_speed_m_s: float, fast_m_s: float, alt1_m: float, alt2_m: float
    ) -> float:
        # FlightTaskAuto's land setpoints: MPC_LAND_SPEED below MPC_LAND_ALT2, MPC_Z_VEL_MAX_DN
        # above MPC_LAND_ALT1 (raised to ALT2 when set under it), linear between
        alt1_m = max(alt1_m, alt2_m)
        if height_m <= alt2_m:
            return land_speed_m_s
        if height_m >= alt1_m:
            return fast_m_s
        return land_speed_m_s + (fast_m_s - land_speed_m_s) * (height_m - alt2_m) / (alt1_m - alt2_m)


class _ArduPilotProfile(AutopilotProfile):
    def custom_mode_from_command(self, p: Sequence[float]) -> int:
        if not (math.isfinite(p[1]) and p[1] == int(p[1])):
            raise ValueError(f"DO_SET_MODE: bad ArduPilot mode {p[1]}")
        return int(p[1])

    def follow_offset_at_start(self, configured_ned_m, vehicle_ned_m, target_ned_m):
        if configured_ned_m != (0.0, 0.0, 0.0):
            return configured_ned_m
        return (
            vehicle_ned_m[0] - target_ned_m[0],
            vehicle_ned_m[1] - target_ned_m[1],
            vehicle_ned_m[2] - target_ned_m[2],
        )

    def follow_position(
        self, target_ned_m, target_vel_ned_m_s, vehicle_ne_m, distance_m, height_m, offset_ned_m
    ):
        tn, te, td = target_ned_m
        off = offset_ned_m
        return (tn + off[0], te + off[1], td + off[2])

    def land_descent_m_s(self, height_m, land_speed_m_s, fast_m_s, alt1_m, alt2_m):
        # Copter's land_run_vertical_control: LAND_SPEED below LAND_ALT_LOW, above it
        # LAND_SPEED_HIGH (0 by default: WPNAV_SPEED_DN); there is no second height
        return land_speed_m_s if height_m <= alt1_m else fast_m_s


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


PX4: AutopilotProfile = _Px4Profile(
    name="px4",
    mav_autopilot=12,  # MAV_AUTOPILOT_PX4
    firmware_version=0x010E00FF,  # 1.14.0 release
    modes={
        FlightMode.MANUAL: _px4(1),
        FlightMode.POSCTL: _px4(3),
        FlightMode.HOLD: _px4(4, 3),
        FlightMode.TAKEOFF: _px4(4, 2),
        FlightMode.LAND: _px4(4, 6),
        FlightMode.RTL: _px4(4, 5),
        FlightMode.OFFBOARD: _px4(6),
        FlightMode.FOLLOW: _px4(4, 8),
    },
    setpoint_timeout_s=1.0,  # COM_OF_LOSS_T
    setpoint_loss=SetpointLoss.HOLD,
    offboard_needs_stream=True,
    takeoff_needs_guided=False,
    takeoff_alt_is_amsl=True,
    gimbal_needs_primary_control=True,
    param_bytewise=True,
    follow_gated_by_params=False,
    params=(
        LimitParam("MIS_TAKEOFF_ALT", "takeoff_alt_m", 0.5, 100),
        LimitParam("MPC_XY_VEL_MAX", "max_speed_xy_m_s", 0.5, 30),
        LimitParam("MPC_Z_VEL_MAX_UP", "max_speed_up_m_s", 0.5, 8),
        LimitParam("MPC_Z_VEL_MAX_DN", "max_speed_down_m_s", 0.5, 4),
        LimitParam("MPC_TILTMAX_AIR", "max_tilt_deg", 10, 60),
        LimitParam("MPC_LAND_SPEED", "land_speed_m_s", 0.2, 3),
        LimitParam("MPC_LAND_ALT1", "land_alt1_m", 0, 122),
        LimitParam("MPC_LAND_ALT2", "land_alt2_m", 0, 122),
        LimitParam("RTL_RETURN_ALT", "rtl_alt_m", 0, 150),
        LimitParam("FLW_TGT_DST", "follow_distance_m", 1, 100),
        LimitParam("FLW_TGT_HT", "follow_height_m", 1, 100),
        StateParam("COM_OF_LOSS_T", "setpoint_timeout_s", integer=False),
        FixedParam("MNT_MODE_IN", 4),
        FixedParam("SYS_HITL", 0),
        FixedParam("CAL_ACC0_ID", 1310988),
        FixedParam("CAL_GYRO0_ID", 1310988),
        FixedParam("CAL_MAG0_ID", 197388),
    ),
)

ARDUPILOT: AutopilotProfile = _ArduPilotProfile(
    name="ardupilot",
    mav_autopilot=3,  # MAV_AUTOPILOT_ARDUPILOTMEGA
    firmware_version=0x040500FF,  # Copter 4.5.0 release
    modes={
        FlightMode.MANUAL: 0,  # STABILIZE
        FlightMode.POSCTL: 2,  # ALT_HOLD
        FlightMode.HOLD: 5,  # LOITER
        FlightMode.OFFBOARD: 4,  # GUIDED (listed before TAKEOFF: custom_mode 4 decodes to GUIDED)
        FlightMode.TAKEOFF: 4,  # takeoff happens inside GUIDED
        FlightMode.LAND: 9,
        FlightMode.RTL: 6,
        FlightMode.FOLLOW: 23,
        FlightMode.BRAKE: 17,
    },
    setpoint_timeout_s=3.0,  # GUID_TIMEOUT
    setpoint_loss=SetpointLoss.STOP_VELOCITY,
    offboard_needs_stream=False,
    takeoff_needs_guided=True,
    takeoff_alt_is_amsl=False,
    gimbal_needs_primary_control=False,
    param_bytewise=False,
    follow_gated_by_params=True,
    params=(
        LimitParam("WPNAV_SPEED", "max_speed_xy_m_s", 50, 3000, scale=100),
        LimitParam("WPNAV_SPEED_UP", "max_speed_up_m_s", 50, 800, scale=100),
        LimitParam("WPNAV_SPEED_DN", "max_speed_down_m_s", 50, 400, scale=100),
        LimitParam("ANGLE_MAX", "max_tilt_deg", 1000, 6000, scale=100),
        LimitParam("LAND_SPEED", "land_speed_m_s", 20, 300, scale=100),
        LimitParam("LAND_ALT_LOW", "land_alt1_m", 100, 10000, scale=100),
        LimitParam("RTL_ALT", "rtl_alt_m", 0, 15000, scale=100),
        StateParam("GUID_TIMEOUT", "setpoint_timeout_s", integer=False),
        StateParam("SYSID_THISMAV", "sysid", integer=True),
        FixedParam("MNT1_TYPE", 6),
        StateParam("FOLL_ENABLE", "follow_enabled", integer=True, lo_wire=0, hi_wire=1),
        StateParam("FOLL_SYSID", "follow_sysid", integer=True, lo_wire=0, hi_wire=255),
        *(
            LimitParam(f"FOLL_OFS_{ax}", "follow_offset_ned_m", -100, 100, index=i)
            for i, ax in enumerate("XYZ")
        ),
    ),
)

_PROFILES = {p.name: p for p in (PX4, ARDUPILOT)}


def profile(name: str) -> AutopilotProfile:
    try:
        return _PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown autopilot profile {name!r} (known: {', '.join(_PROFILES)})") from None
