"""The pymavlink vehicle link (PX4 or ArduPilot, real or simulated).

* Heartbeat as an onboard controller: component 191, MAV_TYPE_ONBOARD_CONTROLLER,
  MAV_AUTOPILOT_INVALID, at the rate the owner calls :meth:`heartbeat` (1 Hz).
* SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_BODY_NED with type_mask 1479 (velocity + yaw rate).
* Mode handshake in :meth:`engage`: PX4 needs the setpoint stream first (``stream_before_mode``
  setpoints, i.e. at least 1 s at 10 Hz) and then MAV_CMD_DO_SET_MODE to OFFBOARD (main mode 6);
  ArduPilot gets MAV_CMD_DO_SET_MODE to GUIDED (custom mode 4). Repeated once a second until the
  autopilot's heartbeat shows the mode.
* Gimbal: MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE to take primary control, then
  GIMBAL_MANAGER_SET_PITCHYAW (rates with NaN angles, or angles with NaN rates; yaw in the vehicle
  frame); GIMBAL_DEVICE_ATTITUDE_STATUS requested at 50 Hz.
* FOLLOW_TARGET under its own system id (ArduPilot drops messages carrying its own sysid).
* TIMESYNC (``timesync_interval_s``): the autopilot's clock for telemetry stamps (:mod:`.timesync`).
* HOME_POSITION requested once (MAV_CMD_REQUEST_MESSAGE) at the first autopilot heartbeat and read
  whenever it arrives (the geofence is measured from home).

Only the autopilot speaks for the vehicle: its system id is configured (``autopilot_system_id``)
or learned from the first autopilot HEARTBEAT (component 1, not a GCS, not MAV_AUTOPILOT_INVALID);
telemetry (LOCAL_POSITION_NED, ATTITUDE, GLOBAL_POSITION_INT, HOME_POSITION, so the geofence's
home too), COMMAND_ACKs and later heartbeats are read from that system's component 1 only, and
GIMBAL_DEVICE_ATTITUDE_STATUS from any component of that system. Anything else of those types is
ignored, counted per (sysid, compid, type) in ``foreign`` and logged once per source.

With a :class:`~companion.mavlink_signing.LinkSigning` (``vehicle.signing``) every message sent is
signed (FOLLOW_TARGET's encoder too), the timestamp follows the injected clock at each heartbeat,
and unsigned or wrongly signed messages are dropped and counted (``signing.n_rejected``).

Garbage on the link is counted (``n_bad``), logged, and never stops the loop; a message whose
handling raises anyway is counted (``n_errors``), logged once per type, and skipped.
"""

from __future__ import annotations

import logging
import math
import os

from companion.attitude import gimbal_yaw_in_earth_frame, quat_to_euler_deg
from companion.control import GimbalSetpoint, VelocitySetpoint
from companion.mavlink_endpoint import open_mavlink
from companion.mavlink_ids import (
    COMPONENT_AUTOPILOT,
    COMPONENT_CAMERA,
    COMPONENT_ONBOARD_COMPUTER,
    MAV_RESULT_ACCEPTED,
)
from companion.mavlink_signing import LinkSigning
from companion.safety import all_finite
from companion.vehicle.base import FollowTargetFix, LinkError, VehicleLink
from companion.vehicle.timesync import Timesync

log = logging.getLogger(__name__)

#: vehicle messages read from any component of the autopilot's system (the gimbal device, 154);
#: every other one is read from the autopilot component alone
FROM_AUTOPILOT_SYSTEM = frozenset({"GIMBAL_DEVICE_ATTITUDE_STATUS"})
TYPE_MASK_VELOCITY_YAW_RATE = 1479  # 0x05C7: ignore position, acceleration, yaw; use velocity + yaw rate
PX4_MAIN_MODE_OFFBOARD = 6
ARDUPILOT_COPTER_GUIDED = 4


def _mavutil():
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    if not hasattr(mavutil.mavlink, "MAVLINK_MSG_ID_GIMBAL_MANAGER_SET_PITCHYAW"):
        raise LinkError("pymavlink loaded a MAVLink 1 dialect: set MAVLINK20=1 before importing pymavlink")
    return mavutil


class MavlinkVehicleLink(VehicleLink):
    def __init__(
        self,
        url: str,
        *,
        system_id: int = 1,
        component_id: int = COMPONENT_ONBOARD_COMPUTER,
        autopilot: str = "auto",
        stream_before_mode: int = 10,
        follow_system_id: int | None = None,
        gimbal_status_hz: float = 50.0,
        autopilot_system_id: int | None = None,
        signing: LinkSigning | None = None,
        timesync_interval_s: float = 0.0,
    ) -> None:
        super().__init__()
        mavutil = _mavutil()
        self._m = mavutil.mavlink
        if autopilot not in ("auto", "px4", "ardupilot", "generic"):
            raise LinkError(f"autopilot must be auto, px4, ardupilot or generic, got {autopilot!r}")
        try:
            self.conn = open_mavlink(
                url, source_system=system_id, source_component=component_id, dialect="ardupilotmega"
            )
        except (OSError, ValueError) as exc:  # a missing / forbidden serial device, a bad baud
            raise LinkError(f"vehicle link {url!r}: {exc}") from exc
        self.signing = signing
        if signing is not None:
            signing.install(self.conn)
        self.url = url
        self.system_id = system_id
        self.component_id = component_id
        self._autopilot_cfg = autopilot
        self.stream_before_mode = int(stream_before_mode)
        self.gimbal_status_hz = gimbal_status_hz
        self.n_bad = 0
        self.n_velocity = 0
        self._streamed_since_engage = 0
        self._engaging = False
        self._reached_mode = False  # the control mode was reached in this engagement
        self.yielded_mode = False  # ... and then left by someone else: do not fight the pilot
        self._t_last_mode_cmd: float | None = None
        self._gimbal_requested = False
        self._home_requested = False
        self._follow_mav = None
        if follow_system_id is not None:
            if follow_system_id == system_id:
                raise LinkError("FOLLOW_TARGET needs its own system id (the autopilot drops its own sysid)")
            self._follow_mav = self._m.MAVLink(
                self.conn, srcSystem=follow_system_id, srcComponent=component_id
            )
            if signing is not None:
                signing.share_with(self._follow_mav)
        #: the autopilot's clock from TIMESYNC requests every ``timesync_interval_s`` (None: off)
        self.timesync = Timesync(timesync_interval_s) if timesync_interval_s > 0 else None
        self.received_types: dict[str, int] = {}
        self.camera_inbox = None  # set by a CameraComponent sharing this link
        self.camera_component_id = COMPONENT_CAMERA
        # who speaks for the vehicle: the autopilot component (1) of this system, configured or
        # learned from the first autopilot heartbeat; the rest is counted, logged once per source
        if autopilot_system_id is not None and not 1 <= autopilot_system_id <= 255:
            raise LinkError(f"autopilot system id must be 1..255, got {autopilot_system_id}")
        self.autopilot_system_id: int | None = autopilot_system_id
        self.foreign: dict[tuple[int, int, str], int] = {}  # (sysid, compid, type) -> ignored
        self._foreign_logged: set[tuple[int, int]] = set()
        self.n_before_autopilot = 0  # vehicle messages ignored before the autopilot was known
        self.acks: dict[int, int] = {}  # command -> the autopilot's last MAV_RESULT
        self.n_errors = 0  # messages whose handling raised
        self._errors_logged: set[str] = set()
        self._handlers = {
            "HEARTBEAT": self._on_heartbeat,
            "LOCAL_POSITION_NED": self._on_local_position,
            "ATTITUDE": self._on_attitude,
            "GLOBAL_POSITION_INT": self._on_global_position,
            "HOME_POSITION": self._on_home_position,
            "GIMBAL_DEVICE_ATTITUDE_STATUS": self._on_gimbal_status,
            "COMMAND_ACK": self._on_command_ack,
            "TIMESYNC": self._on_timesync,
        }
        log.info("vehicle link %s as %d/%d", url, system_id, component_id)

    # ----- receive ---------------------------------------------------------------------------------
    @property
    def target_system(self) -> int:
        return self.state.system_id or self.system_id

    def poll(self, now_s: float) -> None:
        if self.timesync is not None and self.timesync.due(now_s):
            self.conn.mav.timesync_send(*self.timesync.request(now_s))
            self.n_sent += 1
        while True:
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                return
            self._handle(msg, now_s)

    def wait_received(self, n_total: int, now_s: float, timeout_s: float) -> bool:
        """Block (wall time, as a stall guard) until ``n_total`` messages were received in all."""
        import time

        deadline = time.monotonic() + timeout_s
        while self.n_received < n_total:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            msg = self.conn.recv_match(blocking=True, timeout=min(left, 0.5))
            if msg is not None:
                self._handle(msg, now_s)
        return True

    def _handle(self, msg, now_s: float) -> None:
        """One received message; whatever its handling raises is counted, logged once per message
        type, and never reaches the loop."""
        try:
            self._dispatch(msg, now_s)
        except Exception as exc:
            self.n_errors += 1
            mtype = msg.get_type()
            if mtype not in self._errors_logged:
                self._errors_logged.add(mtype)
                log.error("vehicle link: handling %s raised: %s", mtype, exc, exc_info=exc)

    def _dispatch(self, msg, now_s: float) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.n_bad += 1
            if self.n_bad <= 3:
                log.warning("vehicle link: %d bad bytes skipped", len(msg.get_msgbuf() or b""))
            return
        self.n_received += 1
        self.received_types[mtype] = self.received_types.get(mtype, 0) + 1
        if (
            self.camera_inbox is not None
            and mtype in ("COMMAND_LONG", "COMMAND_INT")
            and msg.target_component in (0, self.camera_component_id)
        ):
            self.camera_inbox.append(msg)  # the camera component answers it
            return
        handler = self._handlers.get(mtype)
        if handler is None:
            return
        if mtype == "HEARTBEAT" or self._from_autopilot(
            msg, mtype, whole_system=mtype in FROM_AUTOPILOT_SYSTEM
        ):
            handler(msg, now_s)

    def _from_autopilot(self, msg, mtype: str, *, whole_system: bool = False) -> bool:
        """Whether ``msg`` comes from the autopilot (``whole_system``: any component of its system,
        as the gimbal device's status does); anything else is counted in :attr:`foreign`."""
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if self.autopilot_system_id is None:
            self.n_before_autopilot += 1  # no autopilot heartbeat yet: nobody speaks for the vehicle
            return False
        if sysid == self.autopilot_system_id and (whole_system or compid == COMPONENT_AUTOPILOT):
            return True
        key = (sysid, compid, mtype)
        self.foreign[key] = self.foreign.get(key, 0) + 1
        if (sysid, compid) not in self._foreign_logged:
            self._foreign_logged.add((sysid, compid))
            log.warning(
                "vehicle link: ignoring %s from %d/%d: the autopilot is %d/%d (counted in foreign)",
                mtype,
                sysid,
                compid,
                self.autopilot_system_id,
                COMPONENT_AUTOPILOT,
            )
        return False

    # one handler per message type read from the autopilot (see :attr:`_handlers`)
    def _on_heartbeat(self, msg, now_s: float) -> None:
        m = self._m
        if not (
            msg.get_srcComponent() == COMPONENT_AUTOPILOT
            and msg.type != m.MAV_TYPE_GCS
            and msg.autopilot != m.MAV_AUTOPILOT_INVALID
        ):
            return  # a GCS, a camera, a gimbal device, another companion: not the vehicle
        if self.autopilot_system_id is None:
            self.autopilot_system_id = msg.get_srcSystem()
            log.info(
                "vehicle link: the autopilot is system %d (its first heartbeat)", self.autopilot_system_id
            )
        if not self._from_autopilot(msg, "HEARTBEAT"):
            return
        st = self.state
        st.t_last_heartbeat_s = now_s
        st.system_id = msg.get_srcSystem()
        st.armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
        st.custom_mode = int(msg.custom_mode)
        if self._autopilot_cfg != "auto":
            st.autopilot = self._autopilot_cfg
        elif msg.autopilot == m.MAV_AUTOPILOT_PX4:
            st.autopilot = "px4"
        elif msg.autopilot == m.MAV_AUTOPILOT_ARDUPILOTMEGA:
            st.autopilot = "ardupilot"
        else:
            st.autopilot = "generic"
        if not self._home_requested:
            self._home_requested = True
            self._command_long(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_HOME_POSITION)
        if not self._gimbal_requested and self.gimbal_status_hz > 0:
            self._gimbal_requested = True
            self._command_long(
                m.MAV_CMD_SET_MESSAGE_INTERVAL,
                m.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS,
                1e6 / self.gimbal_status_hz,
            )

    def _on_local_position(self, msg, now_s: float) -> None:
        st = self.state
        st.north_m, st.east_m, st.down_m = float(msg.x), float(msg.y), float(msg.z)
        st.vn_m_s, st.ve_m_s, st.vd_m_s = float(msg.vx), float(msg.vy), float(msg.vz)
        if self.attitude is not None:
            self.attitude.add_position(
                msg.time_boot_ms / 1000.0,
                now_s,
                (st.north_m, st.east_m, st.down_m),
                (st.vn_m_s, st.ve_m_s, st.vd_m_s),
            )

    def _on_attitude(self, msg, now_s: float) -> None:
        st = self.state
        st.roll_deg, st.pitch_deg, st.yaw_deg = (
            math.degrees(float(v)) for v in (msg.roll, msg.pitch, msg.yaw)
        )
        if self.attitude is not None:
            self.attitude.add_vehicle(
                msg.time_boot_ms / 1000.0,
                now_s,
                (float(msg.roll), float(msg.pitch), float(msg.yaw)),
                (float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)),
            )

    def _on_global_position(self, msg, now_s: float) -> None:
        st = self.state
        st.lat_deg, st.lon_deg = msg.lat / 1e7, msg.lon / 1e7
        st.alt_amsl_m, st.alt_rel_m = msg.alt / 1000.0, msg.relative_alt / 1000.0

    def _on_home_position(self, msg, now_s: float) -> None:
        st = self.state
        if all_finite((msg.x, msg.y)):
            st.home_north_m, st.home_east_m = float(msg.x), float(msg.y)
        if msg.latitude or msg.longitude:
            st.home_lat_deg, st.home_lon_deg = msg.latitude / 1e7, msg.longitude / 1e7

    def _on_gimbal_status(self, msg, now_s: float) -> None:
        st = self.state
        m = self._m
        _, pitch, yaw = quat_to_euler_deg(list(msg.q))
        earth = gimbal_yaw_in_earth_frame(
            int(msg.flags),
            in_vehicle=m.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME,
            in_earth=m.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME,
            yaw_lock=m.GIMBAL_DEVICE_FLAGS_YAW_LOCK,
        )
        if earth and math.isfinite(st.yaw_deg):
            yaw = (yaw - st.yaw_deg + 180.0) % 360.0 - 180.0
        st.gimbal_pitch_deg, st.gimbal_yaw_deg, st.t_gimbal_s = pitch, yaw, now_s
        if self.attitude is not None:
            rates = (
                float(msg.angular_velocity_x),
                float(msg.angular_velocity_y),
                float(msg.angular_velocity_z),
            )
            self.attitude.add_gimbal(
                msg.time_boot_ms / 1000.0, now_s, tuple(float(v) for v in msg.q), rates, earth
            )

    def _on_command_ack(self, msg, now_s: float) -> None:
        self.acks[int(msg.command)] = int(msg.result)
        if msg.result != MAV_RESULT_ACCEPTED:
            log.warning("autopilot refused command %d: result %d", msg.command, msg.result)

    def _on_timesync(self, msg, now_s: float) -> None:
        reply = self.timesync and self.timesync.on_message(int(msg.tc1), int(msg.ts1), now_s)
        if reply:  # the autopilot's request: our clock for it
            self.conn.mav.timesync_send(*reply)

    # ----- send ------------------------------------------------------------------------------------
    def _command_long(self, command: int, *params: float) -> None:
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.target_system, COMPONENT_AUTOPILOT, command, 0, *p)
        self.n_sent += 1

    def heartbeat(self, now_s: float) -> None:
        m = self._m
        if self.signing is not None:
            self.signing.tick()
        self.conn.mav.heartbeat_send(
            m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE
        )
        self.n_sent += 1

    def send_velocity(self, sp: VelocitySetpoint, now_s: float) -> None:
        if not all_finite(sp.values()):
            raise LinkError(f"refusing to send a non-finite velocity setpoint {sp}")
        self.conn.mav.set_position_target_local_ned_send(
            int(now_s * 1000) & 0xFFFFFFFF,
            self.target_system,
            COMPONENT_AUTOPILOT,
            self._m.MAV_FRAME_BODY_NED,
            TYPE_MASK_VELOCITY_YAW_RATE,
            0.0,
            0.0,
            0.0,
            sp.forward_m_s,
            sp.right_m_s,
            sp.down_m_s,
            0.0,
            0.0,
            0.0,
            0.0,
            sp.yaw_rate_rad_s,
        )
        self.n_sent += 1
        self.n_velocity += 1
        if self._engaging:
            self._streamed_since_engage += 1

    def send_gimbal(self, sp: GimbalSetpoint, now_s: float) -> None:
        if not all_finite(sp.used_values()):
            raise LinkError(f"refusing to send a non-finite gimbal setpoint {sp}")
        nan = math.nan
        if sp.mode == "rate":
            pitch, yaw, pr, yr = nan, nan, sp.pitch_rate_rad_s, sp.yaw_rate_rad_s
        else:
            pitch, yaw, pr, yr = sp.pitch_rad, sp.yaw_rad, nan, nan
        self.conn.mav.gimbal_manager_set_pitchyaw_send(
            self.target_system,
            COMPONENT_AUTOPILOT,
            self._m.GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME,
            0,
            pitch,
            yaw,
            pr,
            yr,
        )
        self.n_sent += 1

    def take_gimbal_control(self, now_s: float) -> None:
        self._command_long(
            self._m.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, self.system_id, self.component_id, -1, -1, 0, 0, 0
        )

    @property
    def in_control_mode(self) -> bool:
        st = self.state
        if st.autopilot == "px4":
            return (st.custom_mode >> 16) & 0xFF == PX4_MAIN_MODE_OFFBOARD
        if st.autopilot == "ardupilot":
            return st.custom_mode == ARDUPILOT_COPTER_GUIDED
        return st.autopilot == "generic"

    @property
    def engaged(self) -> bool:
        return self.in_control_mode

    def engage(self, now_s: float) -> None:
        if not self._engaging:
            self._engaging = True
            self._streamed_since_engage = 0
            self._reached_mode = False
            self.yielded_mode = False
        if self.in_control_mode:
            self._reached_mode = True
            return
        if self.state.autopilot in ("unknown", "generic") or self.yielded_mode:
            return
        if self._reached_mode:
            self.yielded_mode = True
            log.warning(
                "the autopilot left the control mode (custom_mode %d): the pilot or a GCS took over; "
                "not asking for it again until tracking restarts",
                self.state.custom_mode,
            )
            self.send_statustext("companion: pilot/GCS changed mode, yielding")
            return
        if self._t_last_mode_cmd is not None and now_s - self._t_last_mode_cmd < 1.0:
            return
        m = self._m
        if self.state.autopilot == "px4":
            if self._streamed_since_engage < self.stream_before_mode:
                return  # PX4 rejects OFFBOARD without a setpoint stream
            self._command_long(
                m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_MODE_OFFBOARD, 0
            )
            log.info("PX4: requesting OFFBOARD after %d setpoints", self._streamed_since_engage)
        elif self.state.autopilot == "ardupilot":
            self._command_long(
                m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ARDUPILOT_COPTER_GUIDED
            )
            log.info("ArduPilot: requesting GUIDED")
        self._t_last_mode_cmd = now_s

    def disengage(self) -> None:
        self._engaging = False
        self._reached_mode = False
        self.yielded_mode = False

    def send_follow_target(self, fix: FollowTargetFix, now_s: float) -> None:
        if self._follow_mav is None:
            raise LinkError("FOLLOW_TARGET is off (no follow system id configured)")
        if not all_finite((fix.lat_deg, fix.lon_deg, fix.alt_amsl_m)):
            raise LinkError(f"refusing to send a non-finite FOLLOW_TARGET {fix}")
        caps, vel = fix.capabilities_and_velocity()
        self._follow_mav.follow_target_send(
            int(now_s * 1000),
            caps,
            round(fix.lat_deg * 1e7),
            round(fix.lon_deg * 1e7),
            float(fix.alt_amsl_m),
            vel,
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            0,
        )
        self.n_sent += 1

    def send_statustext(self, text: str, severity: int = 4) -> None:
        self.conn.mav.statustext_send(severity, text.encode("ascii", "replace")[:50])
        self.n_sent += 1

    def close(self) -> None:
        if self.signing is not None:
            self.signing.close()
        self.conn.close()
