"""The simulated vehicle's MAVLink face: autopilot (system 1, component 1) and gimbal device (154).

:class:`MavlinkLink` is one endpoint (any pymavlink URL: ``udpout:127.0.0.1:14540``,
``udpin:0.0.0.0:14550``, ``tcpin:...``); it counts what it sends (the lockstep protocol needs the
count on the companion link), survives garbage bytes (robust parsing: bad bytes are counted, never
raised) and can write a ``.tlog`` stamped with simulated time.

:class:`VehicleMavlink` is the protocol logic. It answers what MAVSDK, MAVProxy and QGC ask for
(HEARTBEAT 1 Hz from both components, AUTOPILOT_VERSION, HOME_POSITION, PING, TIMESYNC,
SET/GET_MESSAGE_INTERVAL, a minimal parameter protocol, a COMMAND_ACK with a real result for every
command addressed to it), streams telemetry on the simulated-time grid, and turns
SET_POSITION_TARGET_LOCAL_NED and Gimbal Protocol v2 messages into autopilot/gimbal setpoints.
It reads time only from the vehicle state; in lockstep runs its output is a pure function of the
scenario, the seed and the messages it received.
"""

from __future__ import annotations

import logging
import math
import os
import select
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from companion.mavlink_ids import COMPONENT_AUTOPILOT
from flight_sim.autopilot import CommandRejected, FlightMode, Setpoint
from flight_sim.dynamics import VehicleState
from flight_sim.gimbal import euler_to_quaternion, quaternion_to_euler
from flight_sim.timebase import Timebase
from flight_sim.vehicle import SimVehicle

__all__ = ["MavlinkLink", "ReceivedMessage", "VehicleMavlink"]

log = logging.getLogger(__name__)

SYSID = 1
COMP_AUTOPILOT = COMPONENT_AUTOPILOT
COMP_GIMBAL = 154

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FAILED = mavlink.MAV_RESULT_FAILED

# type_mask bits of SET_POSITION_TARGET_LOCAL_NED
_POS_BITS = 1 | 2 | 4
_VEL_BITS = 8 | 16 | 32
_ACC_BITS = 64 | 128 | 256
_FORCE_BIT = 512
_YAW_BIT = 1024
_YAW_RATE_BIT = 2048

#: default telemetry streams: message id -> (component, rate Hz)
DEFAULT_STREAMS: dict[int, tuple[int, float]] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: (COMP_AUTOPILOT, 1.0),
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: (COMP_AUTOPILOT, 2.0),
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: (COMP_AUTOPILOT, 5.0),
    mavlink.MAVLINK_MSG_ID_ATTITUDE: (COMP_AUTOPILOT, 25.0),
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: (COMP_AUTOPILOT, 25.0),
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: (COMP_AUTOPILOT, 25.0),
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: (COMP_AUTOPILOT, 10.0),
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: (COMP_AUTOPILOT, 2.0),
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: (COMP_AUTOPILOT, 0.5),
    mavlink.MAVLINK_MSG_ID_VFR_HUD: (COMP_AUTOPILOT, 4.0),
    mavlink.MAVLINK_MSG_ID_GIMBAL_MANAGER_STATUS: (COMP_AUTOPILOT, 1.0),
    mavlink.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS: (COMP_GIMBAL, 10.0),
}
GIMBAL_HEARTBEAT = -1  # pseudo stream id: the gimbal device's own 1 Hz heartbeat


@dataclass
class ReceivedMessage:
    msg: object
    link_index: int


class MavlinkLink:
    """One MAVLink endpoint of the simulated vehicle."""

    def __init__(self, url: str, index: int = 0, tlog_path: str | Path | None = None) -> None:
        self.url = url
        self.index = index
        try:
            self.conn = mavutil.mavlink_connection(
                url,
                source_system=SYSID,
                source_component=COMP_AUTOPILOT,
                dialect="common",
                autoreconnect=True,
            )
        except Exception as exc:  # pymavlink raises bare Exceptions for bad URLs
            raise ValueError(f"MAVLink endpoint {url!r} could not be opened: {exc}") from exc
        self.conn.mav.robust_parsing = True
        self.sent = 0
        self.received = 0
        self.bad_data = 0
        self._tlog = open(tlog_path, "wb") if tlog_path else None  # noqa: SIM115 (closed in close())
        self._t_us = 0

    def set_time_us(self, t_us: int) -> None:
        self._t_us = t_us

    def send(self, msg, compid: int = COMP_AUTOPILOT) -> None:
        mav = self.conn.mav
        mav.srcComponent = compid
        try:
            mav.send(msg)
        except OSError as exc:  # no peer yet (ECONNREFUSED on udpout); the count still advances
            log.debug("link %s: send failed: %s", self.url, exc)
        self.sent += 1
        if self._tlog is not None:
            self._tlog.write(struct.pack(">Q", self._t_us) + msg.get_msgbuf())

    def poll(self, timeout_s: float = 0.0) -> list:
        """Every complete message now buffered (waits up to ``timeout_s`` for the first byte)."""
        if timeout_s > 0.0:
            fd = self._fileno()
            if fd is not None:
                select.select([fd], [], [], timeout_s)
        out = []
        while True:
            try:
                m = self.conn.recv_msg()
            except (OSError, mavutil.mavlink.MAVError) as exc:
                self.bad_data += 1
                log.debug("link %s: receive error: %s", self.url, exc)
                continue
            if m is None:
                return out
            if m.get_type() == "BAD_DATA":
                self.bad_data += 1
                continue
            self.received += 1
            if self._tlog is not None:
                self._tlog.write(struct.pack(">Q", self._t_us) + m.get_msgbuf())
            out.append(m)

    def _fileno(self) -> int | None:
        port = getattr(self.conn, "port", None)
        try:
            return port.fileno() if port is not None else None
        except (OSError, ValueError):
            return None

    def close(self) -> None:
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None
        self.conn.close()


@dataclass
class _Param:
    name: str
    kind: int  # MAV_PARAM_TYPE_REAL32 or _INT32
    get: Callable[[], float]
    set: Callable[[float], None] | None = None
    lo: float = -math.inf
    hi: float = math.inf


@dataclass
class _Stream:
    msg_id: int
    compid: int
    interval_steps: int  # 0 = disabled
    next_step: int = 0


@dataclass
class _LinkState:
    streams: dict[int, _Stream] = field(default_factory=dict)


class VehicleMavlink:
    """MAVLink protocol logic of the simulated autopilot and gimbal, over one or more links."""

    def __init__(self, vehicle: SimVehicle, links: list[MavlinkLink], timebase: Timebase) -> None:
        self.vehicle = vehicle
        self.links = links
        self.tb = timebase
        self.ap = vehicle.autopilot
        self.gimbal = vehicle.gimbal
        self.profile = self.ap.profile
        self.primary_control = (0, 0)
        self.secondary_control = (0, 0)
        self._last_statustext_ns: dict[str, int] = {}
        self.rejected_setpoints = 0
        self.ignored_gimbal_setpoints = 0
        self._link_state = [_LinkState() for _ in links]
        for ls in self._link_state:
            for mid, (comp, hz) in DEFAULT_STREAMS.items():
                ls.streams[mid] = _Stream(mid, comp, self.tb.steps_for_interval_us(round(1e6 / hz)))
            ls.streams[GIMBAL_HEARTBEAT] = _Stream(GIMBAL_HEARTBEAT, COMP_GIMBAL, self.tb.physics_hz)
        self._params = self._make_params()
        self.follow_enabled = 1  # ArduPilot FOLL_ENABLE (1 here so that Follow works out of the box)
        self.follow_sysid = 0  # ArduPilot FOLL_SYSID: 0 = the first system that sends FOLLOW_TARGET
        self._follow_auto_sysid: int | None = None
        self._follow_last_ns = 0

    # ------------------------------------------------------------------ helpers
    @property
    def state(self) -> VehicleState:
        return self.vehicle.state

    def _time_boot_ms(self) -> int:
        return self.state.t_ns // 1_000_000

    def _send(self, link: MavlinkLink, msg, compid: int = COMP_AUTOPILOT) -> None:
        link.send(msg, compid)

    def _mav(self):
        return self.links[0].conn.mav

    def statustext(
        self, text: str, severity: int = mavlink.MAV_SEVERITY_WARNING, key: str | None = None
    ) -> None:
        """STATUSTEXT on every link, at most once per simulated second per ``key``."""
        now = self.state.t_ns
        k = key or text
        last = self._last_statustext_ns.get(k)
        if last is not None and now - last < 1_000_000_000:
            return
        self._last_statustext_ns[k] = now
        log.log(
            logging.WARNING if severity <= mavlink.MAV_SEVERITY_WARNING else logging.INFO,
            "STATUSTEXT: %s",
            text,
        )
        msg = self._mav().statustext_encode(severity, text[:50].encode(), 0, 0)
        for link in self.links:
            link.send(msg)

    # ------------------------------------------------------------------ telemetry
    def emit_due(self, step: int) -> None:
        """Send every stream message due at physics step ``step`` (on every link)."""
        t_us = self.tb.t_ns(step) // 1000
        for link, ls in zip(self.links, self._link_state):
            link.set_time_us(t_us)
            for st in ls.streams.values():
                if st.interval_steps <= 0 or step < st.next_step:
                    continue
                st.next_step = step + st.interval_steps
                msg = self._build(st.msg_id)
                if msg is not None:
                    self._send(link, msg, st.compid)
        for ev in self.ap.events:
            self.statustext(ev, mavlink.MAV_SEVERITY_INFO)
        self.ap.events.clear()

    def _heartbeat(self, gimbal: bool = False):
        mav = self._mav()
        if gimbal:
            return mav.heartbeat_encode(
                mavlink.MAV_TYPE_GIMBAL, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
            )
        ap = self.ap
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if ap.mode in (
            FlightMode.HOLD,
            FlightMode.BRAKE,
            FlightMode.TAKEOFF,
            FlightMode.LAND,
            FlightMode.RTL,
            FlightMode.OFFBOARD,
            FlightMode.FOLLOW,
        ):
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        if ap.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        status = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
        return mav.heartbeat_encode(
            mavlink.MAV_TYPE_QUADROTOR, self.profile.mav_autopilot, base, ap.custom_mode, status, 3
        )

    def _build(self, msg_id: int):
        mav = self._mav()
        s = self.state
        tb = s.t_ns // 1_000_000
        M = mavlink
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return self._heartbeat()
        if msg_id == GIMBAL_HEARTBEAT:
            return self._heartbeat(gimbal=True)
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            return mav.attitude_encode(
                tb,
                s.roll_rad,
                s.pitch_rad,
                s.yaw_rad,
                s.roll_rate_rad_s,
                s.pitch_rate_rad_s,
                s.yaw_rate_rad_s,
            )
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            q = euler_to_quaternion(s.roll_rad, s.pitch_rad, s.yaw_rad)
            return mav.attitude_quaternion_encode(
                tb, *q, s.roll_rate_rad_s, s.pitch_rate_rad_s, s.yaw_rate_rad_s, [0.0, 0.0, 0.0, 0.0]
            )
        if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return mav.local_position_ned_encode(
                tb, s.north_m, s.east_m, s.down_m, s.v_north_m_s, s.v_east_m_s, s.v_down_m_s
            )
        if msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            hdg = round(math.degrees(s.yaw_rad) * 100) % 36000
            return mav.global_position_int_encode(
                tb,
                round(s.lat_deg * 1e7),
                round(s.lon_deg * 1e7),
                round(s.alt_amsl_m * 1000),
                round(-s.down_m * 1000),
                round(s.v_north_m_s * 100),
                round(s.v_east_m_s * 100),
                round(s.v_down_m_s * 100),
                hdg,
            )
        if msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            vel = round(math.hypot(s.v_north_m_s, s.v_east_m_s) * 100)
            cog = round(math.degrees(math.atan2(s.v_east_m_s, s.v_north_m_s)) * 100) % 36000
            return mav.gps_raw_int_encode(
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
        if msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            sensors = (
                M.MAV_SYS_STATUS_SENSOR_3D_GYRO
                | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | M.MAV_SYS_STATUS_SENSOR_3D_MAG
                | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                | M.MAV_SYS_STATUS_SENSOR_GPS
                | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
                | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                | M.MAV_SYS_STATUS_SENSOR_BATTERY
            )
            minutes = s.t_ns / 60e9
            remaining = max(5, 100 - int(minutes * 4))
            volts = round(16800 - 40 * minutes * 60 / 6)
            return mav.sys_status_encode(
                sensors, sensors, sensors, 250, max(volts, 14000), 800, remaining, 0, 0, 0, 0, 0, 0
            )
        if msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_MC, self.ap.landed_state)
        if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            h = self.vehicle.config.home
            return mav.home_position_encode(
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
                s.t_ns // 1000,
            )
        if msg_id == M.MAVLINK_MSG_ID_VFR_HUD:
            gs = math.hypot(s.v_north_m_s, s.v_east_m_s)
            thr = round(
                100
                * sum(self.vehicle.dynamics.rotor_thrust_n)
                / (4 * self.vehicle.dynamics.airframe.max_thrust_per_rotor_n)
            )
            hdg = round(math.degrees(s.yaw_rad)) % 360
            return mav.vfr_hud_encode(gs, gs, hdg, thr, s.alt_amsl_m, -s.v_down_m_s)
        if msg_id == M.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS:
            g = self.gimbal
            # q's yaw is always relative to the vehicle heading; YAW_LOCK says it is held in the earth frame
            flags = (
                M.GIMBAL_DEVICE_FLAGS_ROLL_LOCK
                | M.GIMBAL_DEVICE_FLAGS_PITCH_LOCK
                | M.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
            )
            if g.yaw_locked_to_earth:
                flags |= M.GIMBAL_DEVICE_FLAGS_YAW_LOCK
            a = g.attitude  # the actual attitude, stabilisation residual included
            return mav.gimbal_device_attitude_status_encode(
                0,
                0,
                tb,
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
        if msg_id == M.MAVLINK_MSG_ID_GIMBAL_MANAGER_STATUS:
            return mav.gimbal_manager_status_encode(
                tb, 0, COMP_GIMBAL, *self.primary_control, *self.secondary_control
            )
        if msg_id == M.MAVLINK_MSG_ID_GIMBAL_MANAGER_INFORMATION:
            lim = self.gimbal.limits
            caps = (
                M.GIMBAL_MANAGER_CAP_FLAGS_HAS_PITCH_AXIS
                | M.GIMBAL_MANAGER_CAP_FLAGS_HAS_PITCH_FOLLOW
                | M.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_AXIS
                | M.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_FOLLOW
                | M.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_LOCK
                | M.GIMBAL_MANAGER_CAP_FLAGS_HAS_ROLL_LOCK
                | M.GIMBAL_MANAGER_CAP_FLAGS_HAS_PITCH_LOCK
            )
            return mav.gimbal_manager_information_encode(
                tb, caps, COMP_GIMBAL, 0.0, 0.0,
                math.radians(lim.pitch_min_deg), math.radians(lim.pitch_max_deg),
                math.radians(lim.yaw_min_deg), math.radians(lim.yaw_max_deg),
            )  # fmt: skip
        if msg_id == M.MAVLINK_MSG_ID_GIMBAL_DEVICE_INFORMATION:
            lim = self.gimbal.limits
            caps = (
                M.GIMBAL_DEVICE_CAP_FLAGS_HAS_PITCH_AXIS
                | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_PITCH_FOLLOW
                | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_YAW_AXIS
                | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_YAW_FOLLOW
                | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_YAW_LOCK
            )
            return mav.gimbal_device_information_encode(
                tb, b"pvtpp", b"sim-gimbal-2axis", b"", 0x01000000, 0x01000000, 154, caps, 0,
                0.0, 0.0, math.radians(lim.pitch_min_deg), math.radians(lim.pitch_max_deg),
                math.radians(lim.yaw_min_deg), math.radians(lim.yaw_max_deg), 0,
            )  # fmt: skip
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (
                M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | (
                    M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                    if self.profile.name == "px4"
                    else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                )
            )
            version = 0x010E00FF if self.profile.name == "px4" else 0x040500FF
            return mav.autopilot_version_encode(
                caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x5056545050000001, [0] * 18
            )
        return None

    # ------------------------------------------------------------------ incoming
    def handle(self, msg, link: MavlinkLink) -> None:
        """Apply one received message now (at the vehicle's current simulated time)."""
        mtype = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src[0] == SYSID and src[1] in (COMP_AUTOPILOT, COMP_GIMBAL):
            return  # our own echo
        handler = getattr(self, f"_on_{mtype.lower()}", None)
        if handler is None:
            return
        try:
            handler(msg, link, src)
        except (ValueError, TypeError, struct.error) as exc:
            log.debug("malformed %s from %s/%s: %s", mtype, *src, exc)
            self.statustext(f"{mtype} rejected: {exc}", key=f"bad-{mtype}")

    def _for_us(self, target_system: int, target_component: int, comps=(0, COMP_AUTOPILOT)) -> bool:
        return target_system in (0, SYSID) and target_component in comps

    def _ack(self, link, command: int, result: int, src, compid: int = COMP_AUTOPILOT) -> None:
        self._send(link, self._mav().command_ack_encode(command, result, 0, 0, src[0], src[1]), compid)

    def _on_heartbeat(self, msg, link, src) -> None:
        pass

    def _on_ping(self, msg, link, src) -> None:
        if msg.target_system == 0 and msg.target_component == 0:
            self._send(link, self._mav().ping_encode(msg.time_usec, msg.seq, src[0], src[1]))

    def _on_timesync(self, msg, link, src) -> None:
        if msg.tc1 == 0:
            self._send(link, self._mav().timesync_encode(self.state.t_ns, msg.ts1))

    # --- parameters
    def _make_params(self) -> dict[str, _Param]:
        ap = self.ap
        R, INT = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32
        from dataclasses import replace

        def lim_setter(attr, scale=1.0):
            def _set(v: float) -> None:
                ap.limits = replace(ap.limits, **{attr: float(v) * scale})

            return _set

        if self.profile.name == "px4":
            ps = [
                _Param(
                    "MIS_TAKEOFF_ALT",
                    R,
                    lambda: ap.limits.takeoff_alt_m,
                    lim_setter("takeoff_alt_m"),
                    0.5,
                    100,
                ),
                _Param(
                    "MPC_XY_VEL_MAX",
                    R,
                    lambda: ap.limits.max_speed_xy_m_s,
                    lim_setter("max_speed_xy_m_s"),
                    0.5,
                    30,
                ),
                _Param(
                    "MPC_Z_VEL_MAX_UP",
                    R,
                    lambda: ap.limits.max_speed_up_m_s,
                    lim_setter("max_speed_up_m_s"),
                    0.5,
                    8,
                ),
                _Param(
                    "MPC_Z_VEL_MAX_DN",
                    R,
                    lambda: ap.limits.max_speed_down_m_s,
                    lim_setter("max_speed_down_m_s"),
                    0.5,
                    4,
                ),
                _Param(
                    "MPC_TILTMAX_AIR", R, lambda: ap.limits.max_tilt_deg, lim_setter("max_tilt_deg"), 10, 60
                ),
                _Param(
                    "MPC_LAND_SPEED",
                    R,
                    lambda: ap.limits.land_speed_m_s,
                    lim_setter("land_speed_m_s"),
                    0.2,
                    3,
                ),
                _Param("RTL_RETURN_ALT", R, lambda: ap.limits.rtl_alt_m, lim_setter("rtl_alt_m"), 0, 150),
                _Param(
                    "FLW_TGT_DST",
                    R,
                    lambda: ap.limits.follow_distance_m,
                    lim_setter("follow_distance_m"),
                    1,
                    100,
                ),
                _Param(
                    "FLW_TGT_HT", R, lambda: ap.limits.follow_height_m, lim_setter("follow_height_m"), 1, 100
                ),
                _Param("COM_OF_LOSS_T", R, lambda: ap.profile.setpoint_timeout_s, None),
                _Param("MNT_MODE_IN", INT, lambda: 4, None),
                _Param("SYS_HITL", INT, lambda: 0, None),
                _Param("CAL_ACC0_ID", INT, lambda: 1310988, None),
                _Param("CAL_GYRO0_ID", INT, lambda: 1310988, None),
                _Param("CAL_MAG0_ID", INT, lambda: 197388, None),
            ]
        else:
            ps = [
                _Param("WPNAV_SPEED", R, lambda: ap.limits.max_speed_xy_m_s * 100, lim_setter("max_speed_xy_m_s", 0.01), 50, 3000),
                _Param("WPNAV_SPEED_UP", R, lambda: ap.limits.max_speed_up_m_s * 100, lim_setter("max_speed_up_m_s", 0.01), 50, 800),
                _Param("WPNAV_SPEED_DN", R, lambda: ap.limits.max_speed_down_m_s * 100, lim_setter("max_speed_down_m_s", 0.01), 50, 400),
                _Param("ANGLE_MAX", R, lambda: ap.limits.max_tilt_deg * 100, lim_setter("max_tilt_deg", 0.01), 1000, 6000),
                _Param("LAND_SPEED", R, lambda: ap.limits.land_speed_m_s * 100, lim_setter("land_speed_m_s", 0.01), 20, 300),
                _Param("RTL_ALT", R, lambda: ap.limits.rtl_alt_m * 100, lim_setter("rtl_alt_m", 0.01), 0, 15000),
                _Param("GUID_TIMEOUT", R, lambda: ap.profile.setpoint_timeout_s, None),
                _Param("SYSID_THISMAV", INT, lambda: SYSID, None),
                _Param("MNT1_TYPE", INT, lambda: 6, None),
                _Param("FOLL_ENABLE", INT, lambda: self.follow_enabled, self._set_foll_enable, 0, 1),
                _Param("FOLL_SYSID", INT, lambda: self.follow_sysid, self._set_foll_sysid, 0, 255),
                *(
                    _Param(f"FOLL_OFS_{ax}", R, (lambda i=i: ap.limits.follow_offset_ned_m[i]), self._ofs_setter(i), -100, 100)
                    for i, ax in enumerate("XYZ")
                ),
            ]  # fmt: skip
        return {p.name: p for p in ps}

    def _encode_param(self, p: _Param) -> float:
        v = p.get()
        if p.kind == mavlink.MAV_PARAM_TYPE_INT32 and self.profile.name == "px4":
            return struct.unpack("<f", struct.pack("<i", int(v)))[0]  # PX4 bytewise encoding
        return float(v)

    def _send_param(self, link, p: _Param) -> None:
        names = list(self._params)
        self._send(
            link,
            self._mav().param_value_encode(
                p.name.encode(), self._encode_param(p), p.kind, len(names), names.index(p.name)
            ),
        )

    def _on_param_request_list(self, msg, link, src) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            for p in self._params.values():
                self._send_param(link, p)

    def _on_param_request_read(self, msg, link, src) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        names = list(self._params)
        pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
        if msg.param_index >= 0:
            if msg.param_index >= len(names):
                self.statustext(f"param index {msg.param_index} out of range", key="param-index")
                return
            p = self._params[names[msg.param_index]]
        else:
            p = self._params.get(pid.rstrip("\x00"))
            if p is None:
                self.statustext(f"unknown parameter {pid!r}", key=f"param-{pid}")
                return
        self._send_param(link, p)

    def _on_param_set(self, msg, link, src) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
        p = self._params.get(pid.rstrip("\x00"))
        if p is None:
            self.statustext(f"unknown parameter {pid!r}", key=f"param-{pid}")
            return
        value = msg.param_value
        if p.kind == mavlink.MAV_PARAM_TYPE_INT32 and self.profile.name == "px4":
            value = struct.unpack("<i", struct.pack("<f", value))[0]
        if p.set is None:
            self.statustext(f"parameter {p.name} is read-only", key=f"ro-{p.name}")
        elif not math.isfinite(value) or not p.lo <= value <= p.hi:
            self.statustext(f"{p.name}={value} out of range {p.lo}..{p.hi}", key=f"range-{p.name}")
        else:
            p.set(value)
        self._send_param(link, p)  # the reply carries the (possibly unchanged) value

    # --- setpoints
    def _on_set_position_target_local_ned(self, msg, link, src) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        try:
            sp = self._resolve_setpoint(msg)
        except ValueError as exc:
            self.rejected_setpoints += 1
            self.ap.setpoints_rejected += 1
            log.debug("SET_POSITION_TARGET_LOCAL_NED from %s/%s rejected: %s", *src, exc)
            self.statustext(f"setpoint rejected: {exc}", key=f"setpoint-{exc}")
            return
        self.ap.submit_setpoint(sp)

    def _resolve_setpoint(self, msg) -> Setpoint:
        mask = msg.type_mask
        frame = msg.coordinate_frame
        if frame not in (1, 7, 8, 9):
            raise ValueError(f"frame {frame} unsupported (use 1, 7, 8 or 9)")
        if mask & _FORCE_BIT or (mask & _ACC_BITS) != _ACC_BITS:
            raise ValueError("acceleration/force setpoints are not supported")
        use_pos = (mask & _POS_BITS) != _POS_BITS
        use_vel = (mask & _VEL_BITS) != _VEL_BITS
        use_yaw = not mask & _YAW_BIT
        use_yaw_rate = not mask & _YAW_RATE_BIT
        if not use_pos and not use_vel:
            raise ValueError(f"type_mask {mask} sets neither position nor velocity")
        if (use_pos and (mask & _POS_BITS)) or (use_vel and (mask & _VEL_BITS)):
            raise ValueError(f"type_mask {mask} ignores only some position/velocity axes")
        values = {}
        for name, used in (
            ("x", use_pos), ("y", use_pos), ("z", use_pos),
            ("vx", use_vel), ("vy", use_vel), ("vz", use_vel),
            ("yaw", use_yaw), ("yaw_rate", use_yaw_rate),
        ):  # fmt: skip
            if used:
                v = float(getattr(msg, name))
                if not math.isfinite(v):
                    raise ValueError(f"{name} is {v}")
                values[name] = v
        s = self.state
        body = frame in (8, 9)
        cy, sy = math.cos(s.yaw_rad), math.sin(s.yaw_rad)

        def rot(x: float, y: float) -> tuple[float, float]:
            return (cy * x - sy * y, sy * x + cy * y) if body else (x, y)

        pos = vel = None
        if use_pos:
            n, e = rot(values["x"], values["y"])
            if frame == 1:
                pos = (n, e, values["z"])
            else:
                pos = (s.north_m + n, s.east_m + e, s.down_m + values["z"])
            if abs(pos[0]) > 1e5 or abs(pos[1]) > 1e5 or abs(pos[2]) > 1e4:
                raise ValueError(f"position {pos} is out of range")
        if use_vel:
            vn, ve = rot(values["vx"], values["vy"])
            vel = (vn, ve, values["vz"])
            if math.hypot(*vel) > 100.0:
                raise ValueError(f"velocity {vel} is out of range")
        yaw = None
        if use_yaw:
            yaw = values["yaw"] + (s.yaw_rad if body else 0.0)
        yaw_rate = values.get("yaw_rate") if use_yaw_rate else None
        return Setpoint(
            s.t_ns, position_ned_m=pos, velocity_ned_m_s=vel, yaw_rad=yaw, yaw_rate_rad_s=yaw_rate
        )

    # --- mission protocol: an empty vehicle (GCSs download the plan at connect); uploads unsupported
    def _on_mission_request_list(self, msg, link, src) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            self._send(link, self._mav().mission_count_encode(src[0], src[1], 0, msg.mission_type))

    def _on_mission_clear_all(self, msg, link, src) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            ack = self._mav().mission_ack_encode(
                src[0], src[1], mavlink.MAV_MISSION_ACCEPTED, msg.mission_type
            )
            self._send(link, ack)

    def _on_mission_count(self, msg, link, src) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            result = mavlink.MAV_MISSION_ACCEPTED if msg.count == 0 else mavlink.MAV_MISSION_UNSUPPORTED
            self._send(link, self._mav().mission_ack_encode(src[0], src[1], result, msg.mission_type))
            if msg.count:
                self.statustext("missions are not supported by this simulator", key="mission-upload")

    # --- follow target

    def _set_foll_enable(self, v: float) -> None:
        self.follow_enabled = int(v)

    def _set_foll_sysid(self, v: float) -> None:
        self.follow_sysid = int(v)
        self._follow_auto_sysid = None

    def _ofs_setter(self, i: int):
        def _set(v: float) -> None:
            from dataclasses import replace

            off = list(self.ap.limits.follow_offset_ned_m)
            off[i] = float(v)
            self.ap.limits = replace(self.ap.limits, follow_offset_ned_m=tuple(off))

        return _set

    def _on_follow_target(self, msg, link, src) -> None:
        from flight_sim.autopilot import TargetFix

        now = self.state.t_ns
        if self.profile.name == "ardupilot":
            if src[0] == SYSID:
                return  # ArduPilot drops FOLLOW_TARGET carrying its own sysid
            want = self.follow_sysid or self._follow_auto_sysid
            if want is None or (self.follow_sysid == 0 and now - self._follow_last_ns > 10_000_000_000):
                want = self._follow_auto_sysid = src[0]
            if src[0] != want:
                return
        if not msg.est_capabilities & 1:
            raise ValueError("FOLLOW_TARGET without the POS capability bit")
        lat, lon, alt = msg.lat / 1e7, msg.lon / 1e7, float(msg.alt)
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
            raise ValueError(f"FOLLOW_TARGET position {lat}, {lon}, {alt} is invalid")
        vel = None
        if msg.est_capabilities & 2:
            vel = tuple(float(v) for v in msg.vel)
            if not all(math.isfinite(v) for v in vel):
                raise ValueError(f"FOLLOW_TARGET velocity {vel} is not finite")
        h = self.vehicle.config.home
        north = math.radians(lat - h.lat_deg) * 6_378_137.0
        east = math.radians(lon - h.lon_deg) * 6_378_137.0 * math.cos(math.radians(h.lat_deg))
        if abs(north) > 1e5 or abs(east) > 1e5:
            raise ValueError(f"FOLLOW_TARGET is {math.hypot(north, east) / 1000:.0f} km away")
        self._follow_last_ns = now
        self.ap.submit_target_fix(TargetFix(now, north, east, h.alt_amsl_m - alt, vel))

    # --- gimbal protocol v2
    def _gimbal_allowed(self, src) -> bool:
        if not self.profile.gimbal_needs_primary_control:
            return True
        return src == self.primary_control or src == self.secondary_control

    def _on_gimbal_manager_set_pitchyaw(self, msg, link, src) -> None:
        if not self._for_us(msg.target_system, msg.target_component, (0, COMP_AUTOPILOT, COMP_GIMBAL)):
            return
        if msg.gimbal_device_id not in (0, 1, COMP_GIMBAL):
            return
        if not self._gimbal_allowed(src):
            self.ignored_gimbal_setpoints += 1
            self.statustext(f"gimbal: {src[0]}/{src[1]} not in control, ignored", key="gimbal-control")
            return
        vals = [msg.pitch, msg.yaw, msg.pitch_rate, msg.yaw_rate]
        self.gimbal.set_pitchyaw(*(math.degrees(v) for v in vals), flags=msg.flags)

    def _on_gimbal_manager_set_attitude(self, msg, link, src) -> None:
        if not self._for_us(msg.target_system, msg.target_component, (0, COMP_AUTOPILOT, COMP_GIMBAL)):
            return
        if not self._gimbal_allowed(src):
            self.ignored_gimbal_setpoints += 1
            return
        q = tuple(msg.q)
        if all(math.isfinite(v) for v in q):
            _, pitch, yaw = quaternion_to_euler(q)
            pitch_d, yaw_d = math.degrees(pitch), math.degrees(yaw)
        else:
            pitch_d = yaw_d = math.nan
        self.gimbal.set_pitchyaw(
            pitch_d,
            yaw_d,
            math.degrees(msg.angular_velocity_y),
            math.degrees(msg.angular_velocity_z),
            msg.flags,
        )

    # --- commands
    def _on_command_long(self, msg, link, src) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(msg.command, params, msg.target_system, msg.target_component, link, src)

    def _on_command_int(self, msg, link, src) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x / 1e7, msg.y / 1e7, msg.z]
        self._command(msg.command, params, msg.target_system, msg.target_component, link, src, is_int=True)

    def _command(
        self, cmd: int, p: list[float], tsys: int, tcomp: int, link, src, is_int: bool = False
    ) -> None:
        if tsys not in (0, SYSID) or tcomp not in (0, COMP_AUTOPILOT, COMP_GIMBAL):
            return
        compid = COMP_GIMBAL if tcomp == COMP_GIMBAL else COMP_AUTOPILOT
        try:
            result = self._run_command(cmd, p, link, src, compid, is_int)
        except CommandRejected as exc:
            self.statustext(str(exc), key=f"cmd-{cmd}")
            result = exc.result
        except (ValueError, OverflowError) as exc:
            self.statustext(f"command {cmd} rejected: {exc}", key=f"cmd-{cmd}")
            result = DENIED
        if result != _ALREADY_ACKED:
            self._ack(link, cmd, result, src, compid)

    def _run_command(self, cmd: int, p: list[float], link, src, compid: int, is_int: bool) -> int:
        M = mavlink
        s = self.state
        ap = self.ap
        if compid == COMP_GIMBAL and cmd not in (
            M.MAV_CMD_REQUEST_MESSAGE,
            M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
            M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
            M.MAV_CMD_SET_MESSAGE_INTERVAL,
        ):
            return UNSUPPORTED
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                ap.arm(s)
            elif p[0] == 0.0:
                ap.disarm(s, force=p[1] == 21196.0)
            else:
                raise CommandRejected(f"arm/disarm param1 must be 0 or 1, got {p[0]}")
            return ACCEPTED
        if cmd == M.MAV_CMD_DO_SET_MODE:
            return self._set_mode(p)
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            alt = p[6]
            if math.isnan(alt):
                rel = None
            elif self.profile.name == "px4":
                rel = alt - self.vehicle.config.home.alt_amsl_m  # PX4: param7 is AMSL
            else:
                rel = alt  # ArduPilot: relative to home
            ap.takeoff(s, rel)
            return ACCEPTED
        if cmd == M.MAV_CMD_NAV_LAND:
            ap.land(s)
            return ACCEPTED
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            ap.set_mode(FlightMode.RTL, s)
            return ACCEPTED
        if cmd == M.MAV_CMD_NAV_LOITER_UNLIM:
            if not ap.armed:
                raise CommandRejected("hold refused: not armed")
            ap.set_mode(FlightMode.HOLD, s)
            return ACCEPTED
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            if p[1] == -1.0:
                return ACCEPTED
            ap.set_max_speed(p[1])
            return ACCEPTED
        if cmd == M.MAV_CMD_DO_REPOSITION:
            lat, lon, alt = p[4], p[5], p[6]
            if not is_int:
                raise CommandRejected("DO_REPOSITION must be sent as COMMAND_INT", UNSUPPORTED)
            if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
                raise CommandRejected(f"DO_REPOSITION: bad position {lat}, {lon}")
            h = self.vehicle.config.home
            north = math.radians(lat - h.lat_deg) * 6_378_137.0
            east = math.radians(lon - h.lon_deg) * 6_378_137.0 * math.cos(math.radians(h.lat_deg))
            down = s.down_m if math.isnan(alt) else h.alt_amsl_m - alt
            ap.reposition(s, north, east, down)
            return ACCEPTED
        if cmd in (
            M.MAV_CMD_REQUEST_MESSAGE,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            M.MAV_CMD_GET_HOME_POSITION,
        ):
            if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
                mid = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            elif cmd == M.MAV_CMD_GET_HOME_POSITION:
                mid = M.MAVLINK_MSG_ID_HOME_POSITION
            else:
                if not math.isfinite(p[0]) or p[0] != int(p[0]) or p[0] < 0:
                    raise CommandRejected(f"REQUEST_MESSAGE: bad message id {p[0]}")
                mid = int(p[0])
            if compid == COMP_GIMBAL and mid not in (
                M.MAVLINK_MSG_ID_GIMBAL_DEVICE_INFORMATION,
                M.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS,
                M.MAVLINK_MSG_ID_HEARTBEAT,
            ):
                return UNSUPPORTED
            msg = self._build(GIMBAL_HEARTBEAT if (compid == COMP_GIMBAL and mid == 0) else mid)
            if msg is None:
                return UNSUPPORTED
            self._ack(link, cmd, ACCEPTED, src, compid)  # ack first, then the message (as PX4)
            self._send(link, msg, compid)
            return _ALREADY_ACKED
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(link, p, compid)
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            st = self._link_state[link.index].streams.get(mid)
            if st is None:
                interval = 0
            else:
                interval = (
                    -1 if st.interval_steps <= 0 else round(st.interval_steps * 1e6 / self.tb.physics_hz)
                )
            self._ack(link, cmd, ACCEPTED, src, compid)
            self._send(link, self._mav().message_interval_encode(max(mid, 0), interval), compid)
            return _ALREADY_ACKED
        if cmd == M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW:
            if p[6] not in (0.0, 1.0, float(COMP_GIMBAL)) and not math.isnan(p[6]):
                raise CommandRejected(f"no gimbal device {p[6]}")
            if not self._gimbal_allowed(src):
                raise CommandRejected(f"gimbal: {src[0]}/{src[1]} is not in control (CONFIGURE first)")
            for name, v in zip(("pitch", "yaw"), p[:2]):
                if not math.isnan(v) and not -180.0 <= v <= 180.0:
                    raise CommandRejected(f"gimbal {name} {v} deg out of range -180..180")
            for name, v in zip(("pitch rate", "yaw rate"), p[2:4]):
                if not math.isnan(v) and not -1000.0 <= v <= 1000.0:
                    raise CommandRejected(f"gimbal {name} {v} deg/s out of range")
            flags = 0 if math.isnan(p[4]) else int(p[4])
            self.gimbal.set_pitchyaw(p[0], p[1], p[2], p[3], flags)
            return ACCEPTED
        if cmd == M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE:
            return self._gimbal_configure(p, src)
        return UNSUPPORTED

    def _set_mode(self, p: list[float]) -> int:
        ap = self.ap
        s = self.state
        base = p[0]
        if not math.isfinite(base) or not int(base) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            raise CommandRejected(f"DO_SET_MODE: base mode {base} without CUSTOM_MODE_ENABLED")
        if self.profile.name == "px4":
            main, sub = p[1], p[2] if math.isfinite(p[2]) else 0.0
            if not (math.isfinite(main) and main == int(main) and sub == int(sub)):
                raise CommandRejected(f"DO_SET_MODE: bad PX4 mode {main}/{sub}")
            custom = (int(main) << 16) | (int(sub) << 24)
            if int(main) == 4 and int(sub) == 0:  # AUTO without sub mode: treat as LOITER
                custom = (4 << 16) | (3 << 24)
        else:
            if not (math.isfinite(p[1]) and p[1] == int(p[1])):
                raise CommandRejected(f"DO_SET_MODE: bad ArduPilot mode {p[1]}")
            custom = int(p[1])
        mode = self.profile.mode_for(custom)
        if mode is FlightMode.FOLLOW and self.profile.name == "ardupilot" and not self.follow_enabled:
            raise CommandRejected("FOLLOW refused: FOLL_ENABLE is 0")
        if mode is None:
            raise CommandRejected(f"DO_SET_MODE: mode {custom:#x} is not supported by this simulator")
        if mode is FlightMode.TAKEOFF and self.profile.name == "px4":
            ap.takeoff(s, None)
        else:
            ap.set_mode(mode, s)
        return ACCEPTED

    def _set_interval(self, link, p: list[float], compid: int) -> int:
        if not math.isfinite(p[0]) or p[0] != int(p[0]):
            raise CommandRejected(f"SET_MESSAGE_INTERVAL: bad message id {p[0]}")
        mid = int(p[0])
        streams = self._link_state[link.index].streams
        if mid not in streams:
            if self._build(mid) is None:
                return UNSUPPORTED
            comp = (
                COMP_GIMBAL if mid == mavlink.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS else COMP_AUTOPILOT
            )
            streams[mid] = _Stream(mid, comp, 0)
        st = streams[mid]
        interval = p[1]
        if not math.isfinite(interval):
            raise CommandRejected(f"SET_MESSAGE_INTERVAL: bad interval {interval}")
        if interval == -1:
            st.interval_steps = 0
        elif interval == 0:
            default = DEFAULT_STREAMS.get(mid)
            st.interval_steps = self.tb.steps_for_interval_us(round(1e6 / default[1])) if default else 0
        elif interval < 0:
            raise CommandRejected(f"SET_MESSAGE_INTERVAL: negative interval {interval}")
        else:
            st.interval_steps = self.tb.steps_for_interval_us(int(interval))
        st.next_step = self.vehicle.step_index
        return ACCEPTED

    def _gimbal_configure(self, p: list[float], src) -> int:
        if not (math.isnan(p[6]) or p[6] in (0.0, 1.0, float(COMP_GIMBAL))):
            raise CommandRejected(f"no gimbal device {p[6]}")

        def resolve(sys_v: float, comp_v: float, current: tuple[int, int]) -> tuple[int, int]:
            for v in (sys_v, comp_v):
                if not math.isfinite(v) or v != int(v) or not -3 <= v <= 255:
                    raise CommandRejected(f"GIMBAL_MANAGER_CONFIGURE: bad id {v}")
            if sys_v == -1:
                return current
            if sys_v == -2:
                return src
            if sys_v == -3:
                return (0, 0) if current == src else current
            if sys_v < 0 or comp_v < 0:
                raise CommandRejected(f"GIMBAL_MANAGER_CONFIGURE: bad id pair {sys_v}/{comp_v}")
            return (int(sys_v), int(comp_v))

        primary = resolve(p[0], p[1], self.primary_control)
        secondary = resolve(p[2], p[3], self.secondary_control)
        self.primary_control, self.secondary_control = primary, secondary
        log.info("gimbal primary control %s, secondary %s", primary, secondary)
        return ACCEPTED


_ALREADY_ACKED = -1  # a handler that sent its own ACK (before its reply message) returns this
