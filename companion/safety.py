"""Failsafes and limits: the last stage before anything reaches MAVLink.

* :class:`Supervisor` is the tracking state machine: IDLE -> ACTIVE (track command) -> COASTING
  (no usable observation: low score, out of view, NaN, tracker error; the predictor drives) ->
  LOST after ``coast_s`` (hold position with the gimbal held, report it; a new track command
  re-acquires). A stop command returns to IDLE and asks for zero velocity at once.
  It is also the **frame watchdog**: no new frame for ``frame_timeout_s`` while following ->
  COASTING ("blind"); no frame for ``coast_s`` after the last usable observation -> LOST (hold).
  A blind loss is re-acquired by the owner when frames return (:attr:`Supervisor.lost_blind`).
* :class:`HeartbeatWatchdog`: the autopilot's heartbeat unseen for ``timeout_s`` -> one hold
  setpoint, then stop commanding (nothing but our own heartbeat is sent) and say so; resume when
  it is back. The check runs every step, so the last follow setpoint goes out at most one step
  (at most one control period) after the timeout; measured on a virtual clock in
  ``tests/companion/test_failsafes.py``.
* :class:`Geofence`: a horizontal radius around home (HOME_POSITION from the autopilot), the
  local origin or a configured latitude/longitude. The owner (:class:`companion.app.Companion`)
  holds at a breach: zero velocity, STATUSTEXT, no more following until a new track command.
* :class:`Limiter` applies the speed, acceleration, yaw-rate, altitude-band and geofence limits
  after every other stage, and :func:`all_finite` guards the wire: a setpoint with a NaN or
  infinite value is never sent.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal

from companion.control import VelocitySetpoint
from pvtpp.compat import StrEnum
from pvtpp.fieldchecks import require_finite, require_integer, require_non_negative, require_positive
from pvtpp.geo import ne_from_geodetic

log = logging.getLogger(__name__)

__all__ = [
    "FenceCheck",
    "Geofence",
    "HeartbeatWatchdog",
    "LimitConfig",
    "Limiter",
    "SafetyConfig",
    "Supervisor",
    "TrackState",
    "all_finite",
]


def all_finite(values: Iterable[float]) -> bool:
    return all(math.isfinite(float(v)) for v in values)


class TrackState(StrEnum):
    IDLE = "IDLE"
    ACTIVE = "ACTIVE"
    COASTING = "COASTING"
    LOST = "LOST"


@dataclass
class LimitConfig:
    max_speed_m_s: float = 12.0  # horizontal (a car at 8 m/s must be followable)
    max_climb_m_s: float = 2.0  # vertical, either way
    max_accel_m_s2: float = 3.0
    max_yaw_rate_deg_s: float = 45.0
    altitude_min_m: float = 5.0  # above the local origin (home)
    altitude_max_m: float = 60.0
    kp_altitude_per_s: float = 0.5  # how hard to push back into the band
    # geofence: horizontal radius around the centre; at or beyond it the companion holds
    # (zero velocity, STATUSTEXT) and stops following until a new track command
    geofence_radius_m: float = 150.0
    # home: HOME_POSITION from the autopilot (the local origin until one arrives);
    # origin: the local NED origin; latlon: geofence_centre_lat_deg / _lon_deg
    geofence_centre: Literal["home", "origin", "latlon"] = "home"
    geofence_centre_lat_deg: float | None = None
    geofence_centre_lon_deg: float | None = None

    def __post_init__(self) -> None:
        # a negative or infinite limit would turn the limiter into an amplifier or a no-op
        require_positive(
            self,
            "max_speed_m_s",
            "max_climb_m_s",
            "max_accel_m_s2",
            "max_yaw_rate_deg_s",
            "kp_altitude_per_s",
            "geofence_radius_m",
            where="safety.limits",
        )
        require_finite(self, "altitude_min_m", "altitude_max_m", where="safety.limits")
        if not self.altitude_min_m < self.altitude_max_m:
            raise ValueError(
                f"safety.limits.altitude_min_m ({self.altitude_min_m}) must be below "
                f"altitude_max_m ({self.altitude_max_m})"
            )
        if self.geofence_centre not in ("home", "origin", "latlon"):
            raise ValueError(f"geofence_centre must be home, origin or latlon, got {self.geofence_centre!r}")
        lat, lon = self.geofence_centre_lat_deg, self.geofence_centre_lon_deg
        if self.geofence_centre == "latlon":
            if lat is None or lon is None:
                raise ValueError(
                    "geofence_centre: latlon needs geofence_centre_lat_deg and geofence_centre_lon_deg"
                )
            if not (
                math.isfinite(lat) and -90.0 <= lat <= 90.0 and math.isfinite(lon) and -180.0 <= lon <= 180.0
            ):
                raise ValueError(f"geofence centre {lat}, {lon} is not a latitude/longitude in degrees")
        elif lat is not None or lon is not None:
            raise ValueError(
                f"geofence_centre_lat_deg / _lon_deg are only used with geofence_centre: latlon "
                f"(it is {self.geofence_centre!r})"
            )


@dataclass
class SafetyConfig:
    coast_s: float = 2.0
    heartbeat_timeout_s: float = 3.0
    # no new frame for this long while following: COASTING (a few frame periods at 30 fps)
    frame_timeout_s: float = 0.3
    # a camera that failed is reopened after source_retry_s, doubling up to source_retry_max_s;
    # after source_retry_attempts failed reopenings in a row the companion holds and exits (code 1)
    source_retry_s: float = 0.5
    source_retry_max_s: float = 8.0
    source_retry_attempts: int = 20
    limits: LimitConfig = field(default_factory=LimitConfig)

    def __post_init__(self) -> None:
        require_non_negative(self, "coast_s", where="safety")
        require_positive(
            self,
            "heartbeat_timeout_s",
            "frame_timeout_s",
            "source_retry_s",
            "source_retry_max_s",
            where="safety",
        )
        if self.source_retry_max_s < self.source_retry_s:
            raise ValueError(
                f"safety.source_retry_max_s ({self.source_retry_max_s}) must be >= "
                f"safety.source_retry_s ({self.source_retry_s})"
            )
        require_integer(self, "source_retry_attempts", minimum=1, where="safety")


@dataclass(frozen=True)
class StateChange:
    t_s: float
    old: TrackState
    new: TrackState
    why: str


class Supervisor:
    """The tracking state machine and the frame watchdog (see the module docstring).

    ``frame_timeout_s`` None: no frame watchdog (only observations move the state).
    """

    def __init__(self, coast_s: float = 2.0, frame_timeout_s: float | None = None) -> None:
        self.coast_s = float(coast_s)
        self.frame_timeout_s = None if frame_timeout_s is None else float(frame_timeout_s)
        self.state = TrackState.IDLE
        self.t_last_valid_s: float | None = None
        self.t_last_frame_s: float | None = None  # when the newest frame arrived (owner's clock)
        self.blind = False  # following without frames (frame watchdog fired, no frame since)
        self.lost_blind = False  # LOST because frames stopped: re-acquire when they return
        self.changes: list[StateChange] = []
        self.stop_pending = False  # a stop was commanded: send zero velocity at once

    def _go(self, t_s: float, new: TrackState, why: str) -> StateChange | None:
        if new == self.state:
            return None
        ch = StateChange(t_s, self.state, new, why)
        log.info("tracking %s -> %s at t=%.3f s: %s", ch.old, ch.new, t_s, why)
        self.state = new
        self.changes.append(ch)
        return ch

    def start(self, t_s: float, why: str = "track command") -> StateChange | None:
        self.t_last_valid_s = t_s
        self.blind = self.lost_blind = False
        return self._go(t_s, TrackState.ACTIVE, why)

    def stop(self, t_s: float, why: str = "stop command") -> StateChange | None:
        self.stop_pending = True
        self.blind = self.lost_blind = False
        return self._go(t_s, TrackState.IDLE, why)

    def observe(self, t_s: float, valid: bool, reason: str = "") -> StateChange | None:
        if self.state not in (TrackState.ACTIVE, TrackState.COASTING):
            return None
        if valid:
            self.t_last_valid_s = t_s
            if self.blind:  # a result of a frame from before the stall: no frame is coming yet
                return None
            return self._go(t_s, TrackState.ACTIVE, "target observed")
        return self._go(t_s, TrackState.COASTING, f"no usable observation ({reason})")

    def frame_arrived(self, t_s: float) -> bool:
        """A new frame arrived at ``t_s``; True when it ends a blind spell (frames are back)."""
        self.t_last_frame_s = t_s
        back = self.blind or self.lost_blind
        self.blind = False
        return back

    def update(self, t_s: float) -> StateChange | None:
        """Time-driven moves: the frame watchdog (ACTIVE -> COASTING) and the coast limit (-> LOST)."""
        if (
            self.following
            and not self.blind
            and self.frame_timeout_s is not None
            and self.t_last_frame_s is not None
            and t_s - self.t_last_frame_s > self.frame_timeout_s
        ):
            self.blind = True
            log.warning("no frame for %.3f s at t=%.3f: coasting blind", t_s - self.t_last_frame_s, t_s)
            return self._go(t_s, TrackState.COASTING, f"no frame for {t_s - self.t_last_frame_s:.1f} s")
        if (
            self.state == TrackState.COASTING
            and self.t_last_valid_s is not None
            and t_s - self.t_last_valid_s > self.coast_s
        ):
            self.lost_blind = self.blind
            why = "no frame" if self.blind else "target lost"
            return self._go(t_s, TrackState.LOST, f"{why} for more than {self.coast_s:g} s")
        return None

    @property
    def following(self) -> bool:
        """True while the predicted box drives the controller."""
        return self.state in (TrackState.ACTIVE, TrackState.COASTING)


class HeartbeatWatchdog:
    def __init__(self, timeout_s: float = 3.0) -> None:
        self.timeout_s = float(timeout_s)
        self.ok = False
        self.lost_events = 0

    def check(self, now_s: float, t_last_heartbeat_s: float | None) -> tuple[bool, str | None]:
        """(commanding allowed, a message when the state changed)."""
        ok = t_last_heartbeat_s is not None and now_s - t_last_heartbeat_s <= self.timeout_s
        msg = None
        if ok != self.ok:
            if ok:
                msg = "autopilot heartbeat received: commanding"
            elif t_last_heartbeat_s is not None:
                self.lost_events += 1
                msg = f"autopilot heartbeat lost for {now_s - t_last_heartbeat_s:.1f} s: stopped commanding"
            self.ok = ok
            if msg:
                (log.info if ok else log.warning)(msg)
        return ok, msg


@dataclass(frozen=True)
class VehicleKinematics:
    """What the limiter needs from telemetry (local NED about the home/origin)."""

    north_m: float
    east_m: float
    down_m: float
    yaw_rad: float


@dataclass(frozen=True)
class FenceCheck:
    """Where the vehicle is relative to the fence centre."""

    north_m: float  # offset of the vehicle from the centre
    east_m: float
    distance_m: float
    radius_m: float
    centre: str  # what the distance is measured from: home / origin / fence centre

    @property
    def outside(self) -> bool:
        return self.distance_m >= self.radius_m


class Geofence:
    """The horizontal fence of :class:`LimitConfig` (``geofence_radius_m`` around ``geofence_centre``).

    ``check`` takes the local position (NED metres about the autopilot's origin), the global
    position and home as the autopilot reported it (NaN for what is unknown). ``home`` uses
    HOME_POSITION's latitude/longitude against the global position (ArduPilot leaves its local
    x/y at 0), else its local x/y against the local position; until the autopilot has reported
    home the local origin stands in (said once in the log).
    """

    def __init__(self, config: LimitConfig | None = None) -> None:
        self.config = config or LimitConfig()
        self._warned: set[str] = set()

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            log.warning(text)

    def check(
        self,
        north_m: float,
        east_m: float,
        lat_deg: float = math.nan,
        lon_deg: float = math.nan,
        *,
        home_north_m: float = math.nan,
        home_east_m: float = math.nan,
        home_lat_deg: float = math.nan,
        home_lon_deg: float = math.nan,
    ) -> FenceCheck | None:
        """The vehicle's offset from the centre, or None when its position is not known."""
        c = self.config
        local = all_finite((north_m, east_m))
        glob = all_finite((lat_deg, lon_deg))
        off: tuple[float, float] | None = None
        centre = c.geofence_centre
        if centre == "latlon":
            if glob:
                off = ne_from_geodetic(lat_deg, lon_deg, c.geofence_centre_lat_deg, c.geofence_centre_lon_deg)
                centre = "fence centre"
            else:
                self._warn_once("latlon", "geofence: no global position yet, the fence cannot be checked")
        elif centre == "home" and glob and all_finite((home_lat_deg, home_lon_deg)):
            # global first: ArduPilot's HOME_POSITION carries x = y = 0 whatever its EKF origin is
            off = ne_from_geodetic(lat_deg, lon_deg, home_lat_deg, home_lon_deg)
        elif centre == "home" and local and all_finite((home_north_m, home_east_m)):
            off = (north_m - home_north_m, east_m - home_east_m)
        elif local:
            if centre == "home":
                self._warn_once("home", "geofence: no HOME_POSITION yet, measuring from the local origin")
            off = (north_m, east_m)
            centre = "origin"
        if off is None:
            return None
        return FenceCheck(off[0], off[1], math.hypot(*off), c.geofence_radius_m, centre)


class Limiter:
    def __init__(self, config: LimitConfig | None = None) -> None:
        self.config = config or LimitConfig()
        self._prev: VelocitySetpoint | None = None

    def reset(self, previous: VelocitySetpoint | None = None) -> None:
        self._prev = previous

    @property
    def previous(self) -> VelocitySetpoint | None:
        """The last limited (finite) setpoint."""
        return self._prev

    def apply(
        self,
        sp: VelocitySetpoint,
        kin: VehicleKinematics | None,
        dt_s: float,
        fence: FenceCheck | None = None,
    ) -> VelocitySetpoint:
        """Limit ``sp``. The geofence part uses ``fence`` (the offset from the fence centre) when
        given, else the local origin and ``geofence_radius_m``."""
        c = self.config
        fwd, right, down, yaw_rate = sp.values()
        # altitude band: push back inside, never further out
        if kin is not None and all_finite((kin.down_m,)):
            alt = -kin.down_m
            if alt < c.altitude_min_m:
                down = min(down, -c.kp_altitude_per_s * (c.altitude_min_m - alt))
            elif alt > c.altitude_max_m:
                down = max(down, c.kp_altitude_per_s * (alt - c.altitude_max_m))
            if alt <= c.altitude_min_m:
                down = min(down, 0.0)
            if alt >= c.altitude_max_m:
                down = max(down, 0.0)
        # geofence: no outward horizontal component at or beyond the radius
        if kin is not None and all_finite((kin.north_m, kin.east_m, kin.yaw_rad)):
            on, oe = (fence.north_m, fence.east_m) if fence is not None else (kin.north_m, kin.east_m)
            r = math.hypot(on, oe)
            if r >= c.geofence_radius_m and r > 0:
                cy, sy = math.cos(kin.yaw_rad), math.sin(kin.yaw_rad)
                vn, ve = fwd * cy - right * sy, fwd * sy + right * cy
                un, ue = on / r, oe / r
                out = vn * un + ve * ue
                if out > 0:
                    vn, ve = vn - out * un, ve - out * ue
                    fwd, right = vn * cy + ve * sy, -vn * sy + ve * cy
        # speed
        h = math.hypot(fwd, right)
        if h > c.max_speed_m_s:
            fwd, right = fwd * c.max_speed_m_s / h, right * c.max_speed_m_s / h
        down = min(max(down, -c.max_climb_m_s), c.max_climb_m_s)
        yr_max = math.radians(c.max_yaw_rate_deg_s)
        yaw_rate = min(max(yaw_rate, -yr_max), yr_max)
        # acceleration (vector change per step), against the previous limited setpoint
        if self._prev is not None and dt_s > 0:
            p = self._prev
            dv = (fwd - p.forward_m_s, right - p.right_m_s, down - p.down_m_s)
            n = math.sqrt(sum(d * d for d in dv))
            lim = c.max_accel_m_s2 * dt_s
            if n > lim:
                k = lim / n
                fwd, right, down = p.forward_m_s + dv[0] * k, p.right_m_s + dv[1] * k, p.down_m_s + dv[2] * k
        out_sp = VelocitySetpoint(fwd, right, down, yaw_rate)
        if all_finite(out_sp.values()):
            self._prev = out_sp
        return out_sp
