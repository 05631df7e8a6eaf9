"""Simulation rates as integer multiples of one base step (the physics step), checked at start-up.

All simulated times are integer nanoseconds computed from integer step counts
(``t_ns = step * 1e9 // physics_hz``), so long runs have no float drift and two runs with the same
rates produce the same time stamps bit for bit. The control tick and the camera exposure grid must
each be a whole number of physics steps; :class:`Timebase` refuses rates that are not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["NS_PER_S", "Rates", "RatesError", "Timebase", "choose_rates"]

NS_PER_S = 1_000_000_000
MIN_PHYSICS_HZ = 200


class RatesError(ValueError):
    """Inconsistent physics / control / camera rates (the message names the offending pair)."""


@dataclass(frozen=True)
class Rates:
    """Physics, control-tick and camera rates in Hz (integers, so every grid is exact)."""

    physics_hz: int = 300
    control_hz: int = 50
    camera_fps: int = 30


class Timebase:
    """The base-step grid: physics steps, control ticks and camera frames as step indices."""

    def __init__(self, rates: Rates | None = None) -> None:
        r = rates or Rates()
        for name in ("physics_hz", "control_hz", "camera_fps"):
            v = getattr(r, name)
            if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
                raise RatesError(f"{name} must be a positive integer, got {v!r}")
        if r.physics_hz < MIN_PHYSICS_HZ:
            raise RatesError(f"physics_hz={r.physics_hz} is below the minimum of {MIN_PHYSICS_HZ} Hz")
        if r.physics_hz % r.control_hz:
            raise RatesError(
                f"control_hz={r.control_hz} does not divide physics_hz={r.physics_hz}: "
                "a control tick must be a whole number of physics steps"
            )
        if r.physics_hz % r.camera_fps:
            raise RatesError(
                f"camera_fps={r.camera_fps} does not divide physics_hz={r.physics_hz}: "
                "a camera exposure must fall on a physics step"
            )
        self.rates = r
        self.physics_hz = r.physics_hz
        self.steps_per_tick = r.physics_hz // r.control_hz
        self.steps_per_frame = r.physics_hz // r.camera_fps

    @property
    def dt_s(self) -> float:
        return 1.0 / self.physics_hz

    def t_ns(self, step: int) -> int:
        """Simulated time of physics step ``step`` (integer ns, exact for any step count)."""
        return step * NS_PER_S // self.physics_hz

    def tick_step(self, tick: int) -> int:
        return tick * self.steps_per_tick

    def frame_step(self, frame: int) -> int:
        return frame * self.steps_per_frame

    def is_frame_step(self, step: int) -> bool:
        return step % self.steps_per_frame == 0

    def frame_at_step(self, step: int) -> int:
        return step // self.steps_per_frame

    def steps_for_interval_us(self, interval_us: int) -> int:
        """A message interval in microseconds, rounded to whole physics steps (at least one)."""
        return max(1, round(interval_us * self.physics_hz / 1_000_000))


def choose_rates(camera_fps: int, control_hz: int = 50, physics_hz: int | None = None):
    """The smallest physics rate >= 300 Hz (or the one asked for) that both grids divide."""
    if physics_hz is None:
        base = math.lcm(int(camera_fps), int(control_hz))
        physics_hz = base * max(1, math.ceil(300 / base))
    return Timebase(Rates(physics_hz=physics_hz, control_hz=control_hz, camera_fps=int(camera_fps)))
