"""The vehicle-link contract: telemetry in, setpoints out, whatever the backend (pymavlink, MAVSDK).

A link is polled by its owner (``poll(now_s)``) and never reads a clock on its own: every send
takes the time from the caller. It counts the messages it sent and received, which lockstep uses.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

from companion.attitude import TelemetryAttitude
from companion.control import GimbalSetpoint, VelocitySetpoint
from companion.vehicle.timesync import Timesync

__all__ = ["FollowTargetFix", "LinkError", "VehicleLink", "VehicleState"]


class LinkError(RuntimeError):
    """A link that cannot be opened (bad URL, port in use) or a setpoint that must not be sent."""


@dataclass
class VehicleState:
    """The latest telemetry (NaN = not received yet). Times are the companion's clock seconds."""

    t_last_heartbeat_s: float | None = None
    autopilot: str = "unknown"  # px4 / ardupilot / generic / unknown
    system_id: int = 0
    armed: bool = False
    custom_mode: int = 0
    north_m: float = math.nan
    east_m: float = math.nan
    down_m: float = math.nan
    vn_m_s: float = math.nan
    ve_m_s: float = math.nan
    vd_m_s: float = math.nan
    roll_deg: float = math.nan
    pitch_deg: float = math.nan
    yaw_deg: float = math.nan
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    alt_amsl_m: float = math.nan
    alt_rel_m: float = math.nan
    # home as the autopilot reports it (HOME_POSITION): local NED about the origin, and global
    home_north_m: float = math.nan
    home_east_m: float = math.nan
    home_lat_deg: float = math.nan
    home_lon_deg: float = math.nan
    gimbal_pitch_deg: float = math.nan  # relative to the body
    gimbal_yaw_deg: float = math.nan
    t_gimbal_s: float | None = None

    def as_log(self) -> dict[str, float | str | bool | None]:
        def n(v: float) -> float | None:
            return round(v, 6) if math.isfinite(v) else None

        return {
            "autopilot": self.autopilot,
            "armed": self.armed,
            "custom_mode": self.custom_mode,
            "north_m": n(self.north_m),
            "east_m": n(self.east_m),
            "down_m": n(self.down_m),
            "vn_m_s": n(self.vn_m_s),
            "ve_m_s": n(self.ve_m_s),
            "vd_m_s": n(self.vd_m_s),
            "roll_deg": n(self.roll_deg),
            "pitch_deg": n(self.pitch_deg),
            "yaw_deg": n(self.yaw_deg),
            "alt_amsl_m": n(self.alt_amsl_m),
        }


@dataclass(frozen=True)
class FollowTargetFix:
    """The target's estimated position for FOLLOW_TARGET (altitude AMSL, as both autopilots want)."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vn_m_s: float = math.nan
    ve_m_s: float = math.nan
    vd_m_s: float = math.nan

    def capabilities_and_velocity(self) -> tuple[int, list[float]]:
        """FOLLOW_TARGET's ``est_capabilities`` (bit 0 POS, bit 1 VEL) and its ``vel`` field: the
        velocity only when all three components are finite, else zeros with VEL unset."""
        vel = [self.vn_m_s, self.ve_m_s, self.vd_m_s]
        if all(math.isfinite(v) for v in vel):
            return 1 | 2, vel
        return 1, [0.0, 0.0, 0.0]


class VehicleLink(ABC):
    """One autopilot. Implementations: :mod:`companion.vehicle.mavlink` (pymavlink) and
    :mod:`companion.vehicle.mavsdk_link` (MAVSDK 4.x native API)."""

    def __init__(self) -> None:
        self.state = VehicleState()
        #: the recent vehicle and gimbal attitudes and positions with their time stamps, for
        #: frames without attitude headers (a backend that fills it says so; empty otherwise).
        #: None: nothing is buffered (set by :func:`companion.factory.telemetry_attitude` only
        #: where the configured camera attitude can read it)
        self.attitude: TelemetryAttitude | None = None
        #: the autopilot's clock from MAVLink TIMESYNC (:mod:`companion.vehicle.timesync`), on a
        #: backend that runs the exchange (pymavlink); None: none
        self.timesync: Timesync | None = None
        self.n_sent = 0
        self.n_received = 0

    @abstractmethod
    def poll(self, now_s: float) -> None:
        """Read everything that arrived and update :attr:`state`."""

    @abstractmethod
    def heartbeat(self, now_s: float) -> None:
        """Send our heartbeat (call at 1 Hz)."""

    @abstractmethod
    def send_velocity(self, sp: VelocitySetpoint, now_s: float) -> None:
        """Stream one body-frame velocity + yaw-rate setpoint. Raises LinkError on non-finite values."""

    @abstractmethod
    def send_gimbal(self, sp: GimbalSetpoint, now_s: float) -> None:
        """One gimbal setpoint (after :meth:`take_gimbal_control`)."""

    @abstractmethod
    def take_gimbal_control(self, now_s: float) -> None:
        """Become the gimbal manager's primary controller."""

    @abstractmethod
    def engage(self, now_s: float) -> None:
        """Drive the mode handshake (PX4 OFFBOARD after streaming; ArduPilot GUIDED); idempotent.

        Once the autopilot has reached the control mode in this engagement, a later switch away
        from it (the pilot or a GCS chose LAND, HOLD, RTL...) is respected: the link does not ask
        for the mode again until :meth:`disengage` ends the engagement.
        """

    def wait_received(self, n_total: int, now_s: float, timeout_s: float) -> bool:
        """Block (wall time, as a stall guard) until ``n_total`` messages were received in all,
        handling each as :meth:`poll` would (at ``now_s``); False on timeout. Lockstep needs it.
        A link that does not see the messages it receives one by one cannot: LinkError."""
        raise LinkError(f"{type(self).__name__} cannot wait for the MAVLink messages it receives")

    def disengage(self) -> None:  # noqa: B027 - optional
        """End the current engagement; the next :meth:`engage` starts a new mode handshake."""

    def send_follow_target(self, fix: FollowTargetFix, now_s: float) -> None:
        """FOLLOW_TARGET for the autopilot's Follow mode (optional)."""
        raise LinkError(f"{type(self).__name__} does not send FOLLOW_TARGET")

    def send_statustext(self, text: str, severity: int = 4) -> None:  # noqa: B027 - optional
        """A STATUSTEXT to the autopilot / GCS (optional)."""

    @property
    def engaged(self) -> bool:
        return False

    def close(self) -> None:  # noqa: B027 - optional
        """Release the connection."""
