"""Message id -> encoder: every message the simulated vehicle sends from its own state.

One table, :data:`ENCODERS`, serves the telemetry streams, MAV_CMD_REQUEST_MESSAGE and the
message-interval commands; a message the simulator can send is one entry here. An encoder reads the
vehicle's state at the current simulated time and returns a pymavlink message (nothing is sent).
"""

from __future__ import annotations

import functools
import math
import operator
from collections.abc import Callable
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as M

from flight_sim.autopilot import FlightMode
from flight_sim.gimbal import euler_to_quaternion
from flight_sim.mavlink.ids import COMPONENT_GIMBAL

if TYPE_CHECKING:
    from flight_sim.mavlink.server import VehicleMavlink

__all__ = ["ENCODERS", "GIMBAL_HEARTBEAT", "Encoder", "encode"]

Encoder = Callable[["VehicleMavlink"], object]

#: pseudo message id: the gimbal device's own HEARTBEAT (component 154)
GIMBAL_HEARTBEAT = -1


def _flags(prefix: str, *names: str) -> int:
    return functools.reduce(operator.or_, (getattr(M, prefix + n) for n in names))


_SENSORS = _flags(
    "MAV_SYS_STATUS_SENSOR_",
    "3D_GYRO", "3D_ACCEL", "3D_MAG", "ABSOLUTE_PRESSURE", "GPS", "ANGULAR_RATE_CONTROL",
    "ATTITUDE_STABILIZATION", "YAW_POSITION", "Z_ALTITUDE_CONTROL", "XY_POSITION_CONTROL",
    "MOTOR_OUTPUTS", "BATTERY",
)  # fmt: skip
_GIMBAL_AXES = ("HAS_PITCH_AXIS", "HAS_PITCH_FOLLOW", "HAS_YAW_AXIS", "HAS_YAW_FOLLOW", "HAS_YAW_LOCK")
_GIMBAL_DEVICE_CAPS = _flags("GIMBAL_DEVICE_CAP_FLAGS_", *_GIMBAL_AXES)
_GIMBAL_MANAGER_CAPS = _flags("GIMBAL_MANAGER_CAP_FLAGS_", *_GIMBAL_AXES, "HAS_ROLL_LOCK", "HAS_PITCH_LOCK")
#: modes in which the autopilot, not a pilot, is flying (MAV_MODE_FLAG_GUIDED | AUTO)
_AUTONOMOUS_MODES = frozenset(
    {
        FlightMode.HOLD,
        FlightMode.BRAKE,
        FlightMode.TAKEOFF,
        FlightMode.LAND,
        FlightMode.RTL,
        FlightMode.OFFBOARD,
        FlightMode.FOLLOW,
    }
)


def _time_boot_ms(vm: VehicleMavlink) -> int:
    return vm.state.t_ns // 1_000_000


def _gimbal_limits_rad(vm: VehicleMavlink) -> tuple[float, float, float, float]:
    """(pitch min, pitch max, yaw min, yaw max) of the gimbal, radians."""
    lim = vm.gimbal.limits
    return (
        math.radians(lim.pitch_min_deg),
        math.radians(lim.pitch_max_deg),
        math.radians(lim.yaw_min_deg),
        math.radians(lim.yaw_max_deg),
    )


def _heartbeat(vm: VehicleMavlink):
    ap = vm.ap
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if ap.mode in _AUTONOMOUS_MODES:
        base |= M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_AUTO_ENABLED
    if ap.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    status = M.MAV_STATE_ACTIVE if ap.armed else M.MAV_STATE_STANDBY
    return vm.mav().heartbeat_encode(
        M.MAV_TYPE_QUADROTOR, vm.profile.mav_autopilot, base, ap.custom_mode, status, 3
    )


def _gimbal_heartbeat(vm: VehicleMavlink):
    return vm.mav().heartbeat_encode(M.MAV_TYPE_GIMBAL, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)


def _attitude(vm: VehicleMavlink):
    s = vm.state
    return vm.mav().attitude_encode(
        _time_boot_ms(vm),
        s.roll_rad,
        s.pitch_rad,
        s.yaw_rad,
        s.roll_rate_rad_s,
        s.pitch_rate_rad_s,
        s.yaw_rate_rad_s,
    )


def _attitude_quaternion(vm: VehicleMavlink):
    s = vm.state
    q = euler_to_quaternion(s.roll_rad, s.pitch_rad, s.yaw_rad)
    return vm.mav().attitude_quaternion_encode(
        _time_boot_ms(vm), *q, s.roll_rate_rad_s, s.pitch_rate_rad_s, s.yaw_rate_rad_s, [0.0, 0.0, 0.0, 0.0]
    )


def _local_position_ned(vm: VehicleMavlink):
    s = vm.state
    return vm.mav().local_position_ned_encode(
        _time_boot_ms(vm), s.north_m, s.east_m, s.down_m, s.v_north_m_s, s.v_east_m_s, s.v_down_m_s
    )


def _global_position_int(vm: VehicleMavlink):
    s = vm.state
    hdg = round(math.degrees(s.yaw_rad) * 100) % 36000
    return vm.mav().global_position_int_encode(
        _time_boot_ms(vm),
        round(s.lat_deg * 1e7),
        round(s.lon_deg * 1e7),
        round(s.alt_amsl_m * 1000),
        round(-s.down_m * 1000),
        round(s.v_north_m_s * 100),
        round(s.v_east_m_s * 100),
        round(s.v_down_m_s * 100),
        hdg,
    )


def _gps_raw_int(vm: VehicleMavlink):
    s = vm.state
    vel = round(math.hypot(s.v_north_m_s, s.v_east_m_s) * 100)
    cog = round(math.degrees(math.atan2(s.v_east_m_s, s.v_north_m_s)) * 100) % 36000
    return vm.mav().gps_raw_int_encode(
        s.t_ns // 1000,
        M.GPS_FIX_TYPE_3D_FIX,
        round(s.lat_deg * 1e7),
        round(s.lon_deg * 1e7),
        round(s.alt_amsl_m * 1000),
        80,
        120,
        vel,
        cog,
        14,
    )


def _sys_status(vm: VehicleMavlink):
    minutes = vm.state.t_ns / 60e9
    remaining = max(5, 100 - int(minutes * 4))
    volts = round(16800 - 40 * minutes * 60 / 6)
    return vm.mav().sys_status_encode(
        _SENSORS, _SENSORS, _SENSORS, 250, max(volts, 14000), 800, remaining, 0, 0, 0, 0, 0, 0
    )


def _extended_sys_state(vm: VehicleMavlink):
    return vm.mav().extended_sys_state_encode(M.MAV_VTOL_STATE_MC, vm.ap.landed_state)


def _home_position(vm: VehicleMavlink):
    h = vm.vehicle.config.home
    return vm.mav().home_position_encode(
        round(h.lat_deg * 1e7),
        round(h.lon_deg * 1e7),
        round(h.alt_amsl_m * 1000),
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        vm.state.t_ns // 1000,
    )


def _vfr_hud(vm: VehicleMavlink):
    s = vm.state
    dyn = vm.vehicle.dynamics
    gs = math.hypot(s.v_north_m_s, s.v_east_m_s)
    thr = round(100 * sum(dyn.rotor_thrust_n) / (4 * dyn.airframe.max_thrust_per_rotor_n))
    hdg = round(math.degrees(s.yaw_rad)) % 360
    return vm.mav().vfr_hud_encode(gs, gs, hdg, thr, s.alt_amsl_m, -s.v_down_m_s)


def _gimbal_device_attitude_status(vm: VehicleMavlink):
    g = vm.gimbal
    # q's yaw is always relative to the vehicle heading; YAW_LOCK says it is held in the earth frame
    flags = (
        M.GIMBAL_DEVICE_FLAGS_ROLL_LOCK
        | M.GIMBAL_DEVICE_FLAGS_PITCH_LOCK
        | M.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
    )
    if g.yaw_locked_to_earth:
        flags |= M.GIMBAL_DEVICE_FLAGS_YAW_LOCK
    a = g.attitude  # the actual attitude, stabilisation residual included
    return vm.mav().gimbal_device_attitude_status_encode(
        0,
        0,
        _time_boot_ms(vm),
        flags,
        list(g.quaternion()),
        0.0,
        math.radians(a.pitch_rate_deg_s),
        math.radians(a.yaw_rate_deg_s),
        0,
        math.radians(a.yaw_deg),
        math.radians(a.yaw_rate_deg_s),
        0,
    )


def _gimbal_manager_status(vm: VehicleMavlink):
    gm = vm.gimbal_manager
    return vm.mav().gimbal_manager_status_encode(
        _time_boot_ms(vm), 0, COMPONENT_GIMBAL, *gm.primary_control, *gm.secondary_control
    )


def _gimbal_manager_information(vm: VehicleMavlink):
    return vm.mav().gimbal_manager_information_encode(
        _time_boot_ms(vm), _GIMBAL_MANAGER_CAPS, COMPONENT_GIMBAL, 0.0, 0.0, *_gimbal_limits_rad(vm)
    )


def _gimbal_device_information(vm: VehicleMavlink):
    return vm.mav().gimbal_device_information_encode(
        _time_boot_ms(vm), b"pvtpp", b"sim-gimbal-2axis", b"", 0x01000000, 0x01000000, COMPONENT_GIMBAL,
        _GIMBAL_DEVICE_CAPS, 0, 0.0, 0.0, *_gimbal_limits_rad(vm), 0,
    )  # fmt: skip


def _autopilot_version(vm: VehicleMavlink):
    param_encoding = (
        M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        if vm.profile.param_bytewise
        else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    )
    caps = (
        M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | param_encoding
    )
    return vm.mav().autopilot_version_encode(
        caps,
        vm.profile.firmware_version,
        0,
        0,
        0,
        [0] * 8,
        [0] * 8,
        [0] * 8,
        0,
        0,
        0x5056545050000001,
        [0] * 18,
    )


ENCODERS: dict[int, Encoder] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    GIMBAL_HEARTBEAT: _gimbal_heartbeat,
    M.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: _attitude_quaternion,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position_ned,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position_int,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: _gps_raw_int,
    M.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _extended_sys_state,
    M.MAVLINK_MSG_ID_HOME_POSITION: _home_position,
    M.MAVLINK_MSG_ID_VFR_HUD: _vfr_hud,
    M.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS: _gimbal_device_attitude_status,
    M.MAVLINK_MSG_ID_GIMBAL_MANAGER_STATUS: _gimbal_manager_status,
    M.MAVLINK_MSG_ID_GIMBAL_MANAGER_INFORMATION: _gimbal_manager_information,
    M.MAVLINK_MSG_ID_GIMBAL_DEVICE_INFORMATION: _gimbal_device_information,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: _autopilot_version,
}


def encode(vm: VehicleMavlink, msg_id: int):
    """The message ``msg_id`` as the vehicle would send it now, or None when the simulator has none."""
    encoder = ENCODERS.get(msg_id)
    return None if encoder is None else encoder(vm)
