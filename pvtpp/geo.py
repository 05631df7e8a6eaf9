"""Geodesy shared by the vehicle side and the companion: one Earth radius, one tangent-plane mapping,
one Euler-to-quaternion conversion (the simulator encodes the gimbal's attitude with it, the
companion rebuilds a headerless frame's attitude with it).

Positions near a reference point are mapped to local north / east metres with the equirectangular
approximation (exact enough over a few km, which is what a follow flight spans). The simulator's
state, the autopilot's reported position and the companion's geofence all use these two functions,
so a position written by one side reads back to the same metres on the other.
"""

from __future__ import annotations

import math

__all__ = ["EARTH_RADIUS_M", "euler_to_quaternion", "geodetic_from_ne", "ne_from_geodetic"]

#: WGS-84 equatorial radius, the sphere of the tangent-plane mapping
EARTH_RADIUS_M = 6_378_137.0


def ne_from_geodetic(lat_deg: float, lon_deg: float, lat0_deg: float, lon0_deg: float) -> tuple[float, float]:
    """(north, east) metres of a position from a reference point.

    A longitude difference beyond ±180° is taken the short way round the antimeridian; within it
    the difference is used as it is (no float round trip through the wrap).
    """
    north = math.radians(lat_deg - lat0_deg) * EARTH_RADIUS_M
    dlon = lon_deg - lon0_deg
    if not -180.0 <= dlon <= 180.0:
        dlon = (dlon + 180.0) % 360.0 - 180.0
    east = math.radians(dlon) * EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))
    return north, east


def geodetic_from_ne(lat0_deg: float, lon0_deg: float, north_m: float, east_m: float) -> tuple[float, float]:
    """(lat_deg, lon_deg) of a north / east offset from a reference point, the inverse of :func:`ne_from_geodetic`."""
    lat = lat0_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon0_deg + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))))
    return lat, lon


def euler_to_quaternion(
    roll_rad: float, pitch_rad: float, yaw_rad: float
) -> tuple[float, float, float, float]:
    """Aerospace Z-Y-X (yaw, then pitch, then roll) angles in radians to a unit quaternion (w, x, y, z)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )
