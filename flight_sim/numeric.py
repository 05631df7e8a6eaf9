"""Small numeric rules shared by the autopilot, its control cascade and the gimbal."""

from __future__ import annotations

import math

__all__ = ["clamp", "wrap_180_deg", "wrap_pi"]


def clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def wrap_pi(a: float) -> float:
    """An angle in radians wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def wrap_180_deg(a: float) -> float:
    """An angle in degrees wrapped to [-180, 180)."""
    return (a + 180.0) % 360.0 - 180.0
