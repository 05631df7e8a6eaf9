"""FOLLOW_TARGET in: the target's reported position, validated and resolved to local NED.

Where the profile gates following by parameters (ArduPilot's ``FOLL_ENABLE`` / ``FOLL_SYSID``),
reports carrying the vehicle's own system id are dropped and only the chosen system is followed:
``FOLL_SYSID`` 0 means the first system that sends, until it has been silent for 10 s.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from flight_sim.autopilot import TargetFix
from flight_sim.mavlink.ids import SYSTEM_ID
from pvtpp.geo import ne_from_geodetic

if TYPE_CHECKING:
    from flight_sim.mavlink.server import VehicleMavlink

__all__ = ["FollowTargetInput", "on_follow_target"]

_AUTO_SYSID_SILENCE_NS = 10_000_000_000


class FollowTargetInput:
    """FOLL_ENABLE / FOLL_SYSID and which system is being followed."""

    def __init__(self) -> None:
        self.enabled = 1  # FOLL_ENABLE (1 here so that Follow works out of the box)
        self.sysid = 0  # FOLL_SYSID: 0 = the first system that sends FOLLOW_TARGET
        self._auto_sysid: int | None = None
        self._last_ns = 0

    def set_enabled(self, v: float) -> None:
        self.enabled = int(v)

    def set_sysid(self, v: float) -> None:
        self.sysid = int(v)
        self._auto_sysid = None

    def accepts(self, sender_sysid: int, now_ns: int) -> bool:
        """Whether a report from ``sender_sysid`` is the one to follow (FOLL_SYSID rules)."""
        if sender_sysid == SYSTEM_ID:
            return False  # ArduPilot drops FOLLOW_TARGET carrying its own sysid
        want = self.sysid or self._auto_sysid
        if want is None or (self.sysid == 0 and now_ns - self._last_ns > _AUTO_SYSID_SILENCE_NS):
            want = self._auto_sysid = sender_sysid
        return sender_sysid == want

    def used(self, now_ns: int) -> None:
        self._last_ns = now_ns


def on_follow_target(vm: VehicleMavlink, msg, link, src) -> None:
    now = vm.state.t_ns
    if vm.profile.follow_gated_by_params and not vm.follow.accepts(src[0], now):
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
    h = vm.vehicle.config.home
    north, east = ne_from_geodetic(lat, lon, h.lat_deg, h.lon_deg)
    if abs(north) > 1e5 or abs(east) > 1e5:
        raise ValueError(f"FOLLOW_TARGET is {math.hypot(north, east) / 1000:.0f} km away")
    vm.follow.used(now)
    vm.ap.submit_target_fix(TargetFix(now, north, east, h.alt_amsl_m - alt, vel))
