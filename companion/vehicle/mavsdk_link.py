"""The MAVSDK vehicle link: the same contract on the ``mavsdk`` 4.x native API (libcmavsdk).

MAVSDK owns the MAVLink details here: it sends the companion's heartbeat itself (so
:meth:`heartbeat` only counts), streams the last offboard setpoint at ~20 Hz (frame 8,
type_mask 1479 for body velocities) and maps OFFBOARD / GUIDED to the autopilot it found.
Telemetry arrives on MAVSDK's threads through subscriptions and is stamped with the injected
clock. Lockstep needs message counts MAVSDK does not expose: use the pymavlink link there.
FOLLOW_TARGET is not offered (MAVSDK sends it under its own system id only through FollowMe).
"""

from __future__ import annotations

import logging
import math
import threading

from companion.control import GimbalSetpoint, VelocitySetpoint
from companion.safety import all_finite
from companion.vehicle.base import LinkError, VehicleLink
from pvtpp.clock import Clock

log = logging.getLogger(__name__)


def mavsdk_url(url: str) -> str:
    """pymavlink-style ``udpin:HOST:PORT`` -> MAVSDK's ``udpin://HOST:PORT`` (others unchanged)."""
    for scheme in ("udpin", "udpout", "tcpin", "tcpout", "serial"):
        if url.startswith(scheme + ":") and not url.startswith(scheme + "://"):
            return f"{scheme}://{url[len(scheme) + 1 :]}"
    return url


class MavsdkVehicleLink(VehicleLink):
    def __init__(self, url: str, clock: Clock, *, discover_timeout_s: float = 0.0) -> None:
        super().__init__()
        from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk

        self.clock = clock
        self.url = mavsdk_url(url)
        self._sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
        result = self._sdk.add_any_connection(self.url)
        if result != ConnectionResult.SUCCESS:
            self._sdk.destroy()
            raise LinkError(f"MAVSDK cannot open {self.url}: {result}")
        self._lock = threading.Lock()
        self._system = None
        self._offboard = None
        self._gimbal = None
        self._telemetry = None
        self._offboard_started = False
        self._streamed = 0
        self._handles: list[tuple[object, str, object]] = []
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
        ]
        self._update_autopilot()
        log.info("MAVSDK found an autopilot on %s", self.url)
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

    def _on_att(self, e, *_):
        with self._lock:
            self.state.roll_deg, self.state.pitch_deg, self.state.yaw_deg = e.roll_deg, e.pitch_deg, e.yaw_deg
            self.n_received += 1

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

    def send_gimbal(self, sp: GimbalSetpoint, now_s: float) -> None:
        if not all_finite(sp.used_values()):
            raise LinkError(f"refusing to send a non-finite gimbal setpoint {sp}")
        if self._gimbal is None:
            raise LinkError("no autopilot discovered yet")
        from mavsdk.plugins.gimbal.gimbal import GimbalMode, SendMode

        done = lambda *a: None  # noqa: E731 - results are logged by MAVSDK
        if sp.mode == "rate":
            self._gimbal.set_angular_rates_async(
                0,
                0.0,
                math.degrees(sp.pitch_rate_rad_s),
                math.degrees(sp.yaw_rate_rad_s),
                GimbalMode.YAW_FOLLOW,
                SendMode.STREAM,
                done,
            )
        else:
            self._gimbal.set_angles_async(
                0,
                0.0,
                math.degrees(sp.pitch_rad),
                math.degrees(sp.yaw_rad),
                GimbalMode.YAW_FOLLOW,
                SendMode.STREAM,
                done,
            )
        self.n_sent += 1

    def take_gimbal_control(self, now_s: float) -> None:
        if self._gimbal is None:
            return
        from mavsdk.plugins.gimbal.gimbal import ControlMode

        self._gimbal.take_control_async(0, ControlMode.PRIMARY, lambda *a: None)
        self.n_sent += 1

    def engage(self, now_s: float) -> None:
        if self._offboard is None or self._offboard_started or self._streamed < 1:
            return
        self._offboard_started = True  # MAVSDK streams the setpoint itself and sends the mode change
        self._offboard.start_async(lambda result, *_: log.info("MAVSDK offboard start: %s", result))
        self.n_sent += 1

    def disengage(self) -> None:
        # MAVSDK stops streaming by itself when the mode is changed elsewhere; a new engagement
        # may start offboard again
        self._offboard_started = False

    @property
    def engaged(self) -> bool:
        return bool(self._offboard is not None and self._offboard.is_active())

    def close(self) -> None:
        for obj, unsub, handle in self._handles:
            try:
                getattr(obj, unsub)(handle)
            except Exception as exc:  # shutting down: report, keep closing
                log.debug("unsubscribe %s: %s", unsub, exc)
        self._handles.clear()
        self._sdk.destroy()
