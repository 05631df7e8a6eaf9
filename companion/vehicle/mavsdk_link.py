"""The MAVSDK vehicle link: the same contract on the ``mavsdk`` 4.x native API (libcmavsdk).

MAVSDK owns the MAVLink details here: it sends the companion's heartbeat itself (so
:meth:`heartbeat` only counts), streams the last offboard setpoint at ~20 Hz (frame 8,
type_mask 1479 for body velocities) and maps OFFBOARD / GUIDED to the autopilot it found.
Telemetry arrives on MAVSDK's threads through subscriptions and is stamped with the injected
clock. For frames without attitude headers (:attr:`attitude`, set where ``camera.attitude`` reads
it) the vehicle's attitude (MAVSDK's ``timestamp_us``: the ATTITUDE's ``time_boot_ms``, with the
body rates of the last angular-velocity update), the gimbal's attitude (its quaternion relative to
the vehicle's heading and its ``timestamp_us``) and the NED position (stamped on arrival: MAVSDK
gives it no time) are queued on those threads and buffered by :meth:`poll` on the caller's.

FOLLOW_TARGET goes out through the MavlinkDirect plugin (any message by name, fields as JSON).
MAVSDK stamps every message it sends with its own system and component id (the ids in a
MavlinkDirect message are ignored on sending; the FollowMe plugin is the GCS side of PX4's
Follow-Me: it switches the autopilot to its follow mode and also sends under MAVSDK's id). So
with ``follow_system_id`` set, the whole MAVSDK link identifies as that system (heartbeat,
setpoints, gimbal, FOLLOW_TARGET), which must differ from the autopilot's (ArduPilot drops
FOLLOW_TARGET carrying its own sysid; ``FOLL_SYSID`` must match).

Lockstep is not possible with this backend: MAVSDK sends heartbeats, repeats the offboard
setpoint, retries commands and requests messages on its own wall-clock threads, and consumes
what it receives without a count, so neither side of a tick's message count is known.
:data:`LOCKSTEP_UNSUPPORTED` says so; ``companion run`` refuses the combination at start-up.
"""

from __future__ import annotations

import collections
import json
import logging
import math
import threading

from companion.control import GimbalSetpoint, VelocitySetpoint
from companion.mavlink_endpoint import SerialPortError, check_endpoint, parse_serial
from companion.safety import all_finite
from companion.vehicle.base import FollowTargetFix, LinkError, VehicleLink
from pvtpp.clock import Clock

log = logging.getLogger(__name__)

#: why the MAVSDK backend cannot be a lockstep participant (the start-up error names it)
LOCKSTEP_UNSUPPORTED = (
    "the mavsdk vehicle backend cannot run in lockstep: MAVSDK sends heartbeats, offboard setpoint "
    "repeats (20 Hz), command retries and message requests on its own wall-clock threads and "
    "consumes received messages without counting them, so the MAVLink counts a lockstep tick "
    "needs (LockstepTick/LockstepDone n_mavlink) are not deterministic; use the pymavlink backend "
    "(a pymavlink URL such as udpin:HOST:PORT, vehicle.backend auto or pymavlink) with lockstep"
)


def mavsdk_url(url: str) -> str:
    """pymavlink-style ``udpin:HOST:PORT`` -> MAVSDK's ``udpin://HOST:PORT`` (others unchanged).

    A serial endpoint (``serial:DEV[:BAUD]``, ``/dev/ttyACM0``) becomes ``serial://DEV:BAUD`` with
    the baud spelled out (:data:`companion.mavlink_endpoint.DEFAULT_BAUD` when none is given)."""
    ep = parse_serial(url)
    if ep is not None:
        return ep.mavsdk_url
    for scheme in ("udpin", "udpout", "tcpin", "tcpout"):
        if url.startswith(scheme + ":") and not url.startswith(scheme + "://"):
            return f"{scheme}://{url[len(scheme) + 1 :]}"
    return url


class MavsdkVehicleLink(VehicleLink):
    def __init__(
        self,
        url: str,
        clock: Clock,
        *,
        discover_timeout_s: float = 0.0,
        system_id: int | None = None,
        component_id: int | None = None,
        follow_system_id: int | None = None,
    ) -> None:
        """``system_id`` / ``component_id``: our MAVLink identity (MAVSDK's companion-computer
        default, 1/195, when None); ``follow_system_id`` replaces the system id (see the module
        docstring) and turns FOLLOW_TARGET on."""
        super().__init__()
        from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk

        self.clock = clock
        self.url = mavsdk_url(url)
        try:  # a missing serial port: MAVSDK would only say CONNECTION_ERROR
            check_endpoint(self.url)
        except (SerialPortError, ValueError) as exc:
            raise LinkError(f"vehicle link {url!r}: {exc}") from None
        cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        if follow_system_id is not None:
            system_id = follow_system_id
        if system_id is not None:
            if not 1 <= int(system_id) <= 255:
                raise LinkError(f"MAVLink system id must be 1..255, got {system_id}")
            cfg.system_id = int(system_id)
        if component_id is not None:
            if not 1 <= int(component_id) <= 255:
                raise LinkError(f"MAVLink component id must be 1..255, got {component_id}")
            cfg.component_id = int(component_id)
        self.system_id, self.component_id = cfg.system_id, cfg.component_id
        self.follow_system_id = follow_system_id
        self._sdk = Mavsdk(cfg)
        result = self._sdk.add_any_connection(self.url)
        if result != ConnectionResult.SUCCESS:
            self._sdk.destroy()
            raise LinkError(f"MAVSDK cannot open {self.url}: {result}")
        self._lock = threading.Lock()
        self._system = None
        self._offboard = None
        self._gimbal = None
        self._telemetry = None
        self._direct = None
        self._follow_problem: str | None = None
        self._offboard_started = False
        self._streamed = 0
        self.n_follow_target = 0
        self._handles: list[tuple[object, str, object]] = []
        #: telemetry for :attr:`attitude` from MAVSDK's threads, buffered by :meth:`poll`
        self._telemetry_queue: collections.deque[tuple] = collections.deque(maxlen=1024)
        self._rates = (math.nan, math.nan, math.nan)  # the last body rates (rad/s)
        # async MAVSDK calls whose result callback has not come yet: MAVSDK 4.1 calls a pending
        # command's callback into the plugin even after the plugin was destroyed (a segfault in
        # OffboardImpl::receive_command_result), so close() waits for them first
        self._pending = 0
        self._pending_cv = threading.Condition()
        if discover_timeout_s > 0:
            self._discover(discover_timeout_s)

    def _discover(self, timeout_s: float) -> bool:
        if self._system is not None:
            return True
        system = self._sdk.first_autopilot(timeout_s)
        if system is None:
            return False
        from mavsdk.plugins.gimbal.gimbal import Gimbal
        from mavsdk.plugins.offboard.offboard import Offboard
        from mavsdk.plugins.telemetry.telemetry import Telemetry

        self._system = system
        self._offboard = Offboard(system)
        self._gimbal = Gimbal(system)
        tel = self._telemetry = Telemetry(system)
        self._handles += [
            (tel, "unsubscribe_position_velocity_ned", tel.subscribe_position_velocity_ned(self._on_pv)),
            (tel, "unsubscribe_attitude_euler", tel.subscribe_attitude_euler(self._on_att)),
            (tel, "unsubscribe_position", tel.subscribe_position(self._on_pos)),
            (tel, "unsubscribe_armed", tel.subscribe_armed(self._on_armed)),
            (tel, "unsubscribe_home", tel.subscribe_home(self._on_home)),
            (
                tel,
                "unsubscribe_attitude_angular_velocity_body",
                tel.subscribe_attitude_angular_velocity_body(self._on_rates),
            ),
            (self._gimbal, "unsubscribe_attitude", self._gimbal.subscribe_attitude(self._on_gimbal_attitude)),
        ]
        if self.follow_system_id is not None:
            from mavsdk.plugins.mavlink_direct.mavlink_direct import MavlinkDirect

            self._direct = MavlinkDirect(system)
            ap_id = int(system.get_system_id())
            if ap_id == self.follow_system_id:
                self._follow_problem = (
                    f"FOLLOW_TARGET needs a system id other than the autopilot's ({ap_id}): "
                    "ArduPilot drops its own sysid"
                )
                log.error("MAVSDK link: %s", self._follow_problem)
        self._update_autopilot()
        log.info(
            "MAVSDK found an autopilot on %s (we are %d/%d)", self.url, self.system_id, self.component_id
        )
        return True

    def _update_autopilot(self) -> None:
        from mavsdk import Autopilot

        ap = Autopilot(int(self._system.autopilot_type()))
        self.state.autopilot = {Autopilot.PX4: "px4", Autopilot.ARDUPILOT: "ardupilot"}.get(ap, "generic")

    # telemetry callbacks (MAVSDK threads)
    def _on_pv(self, pv, *_):
        with self._lock:
            st = self.state
            st.north_m, st.east_m, st.down_m = pv.position.north_m, pv.position.east_m, pv.position.down_m
            st.vn_m_s, st.ve_m_s, st.vd_m_s = (
                pv.velocity.north_m_s,
                pv.velocity.east_m_s,
                pv.velocity.down_m_s,
            )
            self.n_received += 1
        if self.attitude is not None:
            p, v = pv.position, pv.velocity
            now = self.clock.now_s()
            ned, vel = (p.north_m, p.east_m, p.down_m), (v.north_m_s, v.east_m_s, v.down_m_s)
            self._telemetry_queue.append(("position", now, now, ned, vel))

    def _on_att(self, e, *_):
        with self._lock:
            self.state.roll_deg, self.state.pitch_deg, self.state.yaw_deg = e.roll_deg, e.pitch_deg, e.yaw_deg
            self.n_received += 1
        if self.attitude is not None:
            rpy = tuple(math.radians(a) for a in (e.roll_deg, e.pitch_deg, e.yaw_deg))
            self._telemetry_queue.append(
                ("vehicle", e.timestamp_us / 1e6, self.clock.now_s(), rpy, self._rates)
            )

    def _on_rates(self, w, *_):
        self._rates = (w.roll_rad_s, w.pitch_rad_s, w.yaw_rad_s)

    def _on_gimbal_attitude(self, a, *_):
        if self.attitude is not None:
            q, w = a.quaternion_forward, a.angular_velocity
            self._telemetry_queue.append(
                (
                    "gimbal",
                    a.timestamp_us / 1e6,
                    self.clock.now_s(),
                    (q.w, q.x, q.y, q.z),
                    (w.roll_rad_s, w.pitch_rad_s, w.yaw_rad_s),
                    False,  # quaternion_forward: yaw from the vehicle's heading
                )
            )

    def _buffer_telemetry(self) -> None:
        """Move the queued telemetry into :attr:`attitude` (on the caller's thread)."""
        att = self.attitude
        add = (
            None
            if att is None
            else {"vehicle": att.add_vehicle, "gimbal": att.add_gimbal, "position": att.add_position}
        )
        while self._telemetry_queue:
            kind, *args = self._telemetry_queue.popleft()
            if add is not None:
                add[kind](*args)

    def _on_pos(self, p, *_):
        with self._lock:
            st = self.state
            st.lat_deg, st.lon_deg = p.latitude_deg, p.longitude_deg
            st.alt_amsl_m, st.alt_rel_m = p.absolute_altitude_m, p.relative_altitude_m
            self.n_received += 1

    def _on_home(self, p, *_):
        with self._lock:
            self.state.home_lat_deg, self.state.home_lon_deg = p.latitude_deg, p.longitude_deg

    def _on_armed(self, armed, *_):
        with self._lock:
            self.state.armed = bool(armed)

    # ----- the contract ----------------------------------------------------------------------------
    def poll(self, now_s: float) -> None:
        self._buffer_telemetry()
        if self._system is None and not self._discover(0.001):
            return
        if self._system.is_connected():
            with self._lock:
                self.state.t_last_heartbeat_s = now_s
            if self.state.autopilot in ("unknown", "generic"):
                self._update_autopilot()

    def heartbeat(self, now_s: float) -> None:
        """MAVSDK sends the heartbeat on its own thread; nothing to do."""

    def send_velocity(self, sp: VelocitySetpoint, now_s: float) -> None:
        if not all_finite(sp.values()):
            raise LinkError(f"refusing to send a non-finite velocity setpoint {sp}")
        if self._offboard is None:
            raise LinkError("no autopilot discovered yet")
        from mavsdk.plugins.offboard.offboard import VelocityBodyYawspeed

        self._offboard.set_velocity_body(
            VelocityBodyYawspeed(sp.forward_m_s, sp.right_m_s, sp.down_m_s, math.degrees(sp.yaw_rate_rad_s))
        )
        self.n_sent += 1
        self._streamed += 1

    def _call_async(self, what: str, fn, *args, log_result: bool = False) -> None:
        """``fn(*args, callback)``, an async MAVSDK call whose result ``close`` waits for."""
        with self._pending_cv:
            self._pending += 1

        def done(result=None, *_):
            if log_result:
                log.info("MAVSDK %s: %s", what, result)
            with self._pending_cv:
                self._pending -= 1
                self._pending_cv.notify_all()

        try:
            fn(*args, done)
        except BaseException:
            done()  # no callback will come
            raise

    def send_gimbal(self, sp: GimbalSetpoint, now_s: float) -> None:
        if not all_finite(sp.used_values()):
            raise LinkError(f"refusing to send a non-finite gimbal setpoint {sp}")
        if self._gimbal is None:
            raise LinkError("no autopilot discovered yet")
        from mavsdk.plugins.gimbal.gimbal import GimbalMode, SendMode

        if sp.mode == "rate":
            fn, pitch, yaw = self._gimbal.set_angular_rates_async, sp.pitch_rate_rad_s, sp.yaw_rate_rad_s
        else:
            fn, pitch, yaw = self._gimbal.set_angles_async, sp.pitch_rad, sp.yaw_rad
        args = (0, 0.0, math.degrees(pitch), math.degrees(yaw), GimbalMode.YAW_FOLLOW, SendMode.STREAM)
        self._call_async("gimbal setpoint", fn, *args)  # results are logged by MAVSDK
        self.n_sent += 1

    def take_gimbal_control(self, now_s: float) -> None:
        if self._gimbal is None:
            return
        from mavsdk.plugins.gimbal.gimbal import ControlMode

        self._call_async(
            "gimbal take control", self._gimbal.take_control_async, 0, ControlMode.PRIMARY, log_result=True
        )
        self.n_sent += 1

    def engage(self, now_s: float) -> None:
        if self._offboard is None or self._offboard_started or self._streamed < 1:
            return
        self._offboard_started = True  # MAVSDK streams the setpoint itself and sends the mode change
        self._call_async("offboard start", self._offboard.start_async, log_result=True)
        self.n_sent += 1

    def disengage(self) -> None:
        # MAVSDK stops streaming by itself when the mode is changed elsewhere; a new engagement
        # may start offboard again
        self._offboard_started = False

    def send_follow_target(self, fix: FollowTargetFix, now_s: float) -> None:
        """FOLLOW_TARGET (position, altitude AMSL, velocity if known) through MavlinkDirect."""
        if self.follow_system_id is None:
            raise LinkError("FOLLOW_TARGET is off (no follow system id configured)")
        if self._follow_problem is not None:
            raise LinkError(self._follow_problem)
        if not all_finite((fix.lat_deg, fix.lon_deg, fix.alt_amsl_m)):
            raise LinkError(f"refusing to send a non-finite FOLLOW_TARGET {fix}")
        if not (-90.0 <= fix.lat_deg <= 90.0 and -180.0 <= fix.lon_deg <= 180.0):
            raise LinkError(
                f"FOLLOW_TARGET position {fix.lat_deg}, {fix.lon_deg} is not a latitude/longitude"
            )
        if self._direct is None:
            raise LinkError("no autopilot discovered yet")
        from mavsdk.plugins.mavlink_direct.mavlink_direct import MavlinkDirectError, MavlinkMessage

        caps, vel = fix.capabilities_and_velocity()
        fields = {
            "timestamp": max(0, int(now_s * 1000)),
            "est_capabilities": caps,
            "lat": round(fix.lat_deg * 1e7),
            "lon": round(fix.lon_deg * 1e7),
            "alt": float(fix.alt_amsl_m),
            "vel": [float(v) for v in vel],
            "acc": [0.0, 0.0, 0.0],
            "attitude_q": [1.0, 0.0, 0.0, 0.0],
            "rates": [0.0, 0.0, 0.0],
            "position_cov": [0.0, 0.0, 0.0],
            "custom_state": 0,
        }
        target = int(self._system.get_system_id())
        msg = MavlinkMessage(
            "FOLLOW_TARGET", self.system_id, self.component_id, target, 0, json.dumps(fields)
        )
        try:
            self._direct.send_message(msg)
        except MavlinkDirectError as exc:
            raise LinkError(f"MAVSDK did not send FOLLOW_TARGET: {exc}") from exc
        self.n_sent += 1
        self.n_follow_target += 1

    @property
    def engaged(self) -> bool:
        return bool(self._offboard is not None and self._offboard.is_active())

    def close(self, pending_timeout_s: float = 5.0) -> None:
        # wall time, on purpose: this waits for MAVSDK's own threads (its command timeouts and
        # retries run on the wall clock), not for anything in the flight's time
        with self._pending_cv:
            if not self._pending_cv.wait_for(lambda: self._pending <= 0, timeout=pending_timeout_s):
                log.warning(
                    "MAVSDK: %d async command(s) still unanswered after %.1f s; destroying anyway",
                    self._pending,
                    pending_timeout_s,
                )
        for obj, unsub, handle in self._handles:
            try:
                getattr(obj, unsub)(handle)
            except Exception as exc:  # shutting down: report, keep closing
                log.debug("unsubscribe %s: %s", unsub, exc)
        self._handles.clear()
        self._sdk.destroy()
