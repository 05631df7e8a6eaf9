"""A two-axis (pitch, yaw) stabilised camera gimbal with limits and a first-order response.

The gimbal device is MAVLink component 154; the gimbal *manager* (Gimbal Protocol v2) runs in the
autopilot (component 1), as in PX4. Conventions (those of GIMBAL_DEVICE_ATTITUDE_STATUS):

* pitch is relative to the horizon (roll and pitch are stabilised), negative = looking down;
* yaw is relative to the vehicle heading (``YAW_IN_VEHICLE_FRAME``), positive = to the right,
  unless a setpoint asks for an earth-frame yaw (``YAW_LOCK`` / ``YAW_IN_EARTH_FRAME``), which the
  gimbal then holds while the vehicle turns.

Each axis is either in angle mode (tracks a target angle) or rate mode (the target moves at the
commanded rate); the actual angle follows the target through a first-order lag of ``tau_s``,
saturated at ``max_rate_deg_s``, and stays within the mechanical limits.

Stabilisation can be imperfect: a :class:`GimbalShake` adds a seeded, band-limited residual to the
*actual* pitch and yaw (what the camera sees, what the device reports); the setpoint dynamics run on
the stabilised angles underneath and never see it.

Setpoints follow the MAVLink NaN semantics: a NaN angle or rate is "not set"; per axis, a finite
angle wins over a finite rate (as ArduPilot does); an axis with neither keeps what it was doing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flight_sim.numeric import clamp, wrap_180_deg
from pvtpp.fieldchecks import non_negative
from pvtpp.geo import euler_to_quaternion

__all__ = ["Gimbal", "GimbalAttitude", "GimbalLimits", "GimbalShake"]

GIMBAL_MANAGER_FLAGS_YAW_LOCK = 16
GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME = 32
GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME = 64


@dataclass(frozen=True)
class GimbalLimits:
    pitch_min_deg: float = -90.0
    pitch_max_deg: float = 30.0
    yaw_min_deg: float = -170.0
    yaw_max_deg: float = 170.0
    max_rate_deg_s: float = 120.0
    tau_s: float = 0.06


@dataclass(frozen=True)
class GimbalAttitude:
    """Gimbal angles (pitch from the horizon, yaw from the vehicle heading) and their rates."""

    pitch_deg: float
    yaw_deg: float
    pitch_rate_deg_s: float
    yaw_rate_deg_s: float
    yaw_earth_deg: float  # vehicle heading + gimbal yaw, wrapped to [-180, 180)


class GimbalShake:
    """The stabilisation residual on (pitch, yaw): per axis a damped oscillator driven by white noise,

        x'' + 2 zeta w x' + w^2 x = s xi(t),   w = 2 pi freq_hz,   s = rms sqrt(4 zeta w^3)

    so that x is stationary with standard deviation ``rms_deg``. Integrated with the exact
    discretisation of the noise-free oscillator per step plus the step's noise impulse; it starts
    from a draw of the stationary distribution. Deterministic for a seed and a step size.
    """

    def __init__(self, rms_deg: float, freq_hz: float = 3.0, damping: float = 0.3, seed: int = 0) -> None:
        non_negative("gimbal shake rms_deg", rms_deg)
        if not (math.isfinite(freq_hz) and freq_hz > 0 and math.isfinite(damping) and damping > 0):
            raise ValueError(f"gimbal shake needs freq_hz > 0 and damping > 0, got {freq_hz!r}, {damping!r}")
        self.rms_deg = float(rms_deg)
        self.omega = 2.0 * math.pi * float(freq_hz)
        self.zeta = float(damping)
        self._sigma = self.rms_deg * math.sqrt(4.0 * self.zeta * self.omega**3)
        self._rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x6A5])
        x0 = self._rng.standard_normal(2) * self.rms_deg
        v0 = self._rng.standard_normal(2) * self.rms_deg * self.omega
        self.x = [float(x0[0]), float(x0[1])]  # degrees: pitch, yaw
        self.v = [float(v0[0]), float(v0[1])]  # degrees per second

    def step(self, dt_s: float) -> None:
        if self.rms_deg == 0.0:
            return
        w, z = self.omega, self.zeta
        noise = self._rng.standard_normal(2)
        # semi-implicit (symplectic) Euler: stable for w dt < 2; the physics step is far below that
        for a in range(2):
            acc = -2.0 * z * w * self.v[a] - w * w * self.x[a]
            self.v[a] += acc * dt_s + self._sigma * math.sqrt(dt_s) * float(noise[a])
            self.x[a] += self.v[a] * dt_s


class Gimbal:
    """The gimbal device model plus its manager's setpoint handling.

    ``pitch_deg`` / ``yaw_deg`` are the stabilised angles the setpoints drive; :attr:`attitude`,
    :meth:`quaternion` and :attr:`actual_pitch_deg` / :attr:`actual_yaw_deg` include the shake.
    """

    def __init__(
        self,
        limits: GimbalLimits | None = None,
        pitch_deg: float = 0.0,
        yaw_deg: float = 0.0,
        shake: GimbalShake | None = None,
    ):
        self.limits = limits or GimbalLimits()
        self.shake = shake
        lim = self.limits
        self.pitch_deg = clamp(pitch_deg, lim.pitch_min_deg, lim.pitch_max_deg)
        self.yaw_deg = clamp(yaw_deg, lim.yaw_min_deg, lim.yaw_max_deg)
        self.pitch_rate_deg_s = 0.0
        self.yaw_rate_deg_s = 0.0
        self._pitch_target = self.pitch_deg
        self._yaw_target = self.yaw_deg  # vehicle frame
        self._pitch_cmd_rate: float | None = None
        self._yaw_cmd_rate: float | None = None
        self._yaw_earth_target: float | None = None  # set while yaw is locked to the earth frame
        self._vehicle_yaw_deg = 0.0
        self.setpoints_applied = 0

    # ------------------------------------------------------------------ setpoints
    def set_pitchyaw(
        self,
        pitch_deg: float,
        yaw_deg: float,
        pitch_rate_deg_s: float,
        yaw_rate_deg_s: float,
        flags: int = 0,
    ) -> None:
        """Apply one Gimbal Protocol v2 setpoint (degrees; NaN = not set). Raises ValueError on inf."""
        for name, v in (
            ("pitch", pitch_deg),
            ("yaw", yaw_deg),
            ("pitch_rate", pitch_rate_deg_s),
            ("yaw_rate", yaw_rate_deg_s),
        ):
            if math.isinf(v):
                raise ValueError(f"gimbal {name} is infinite")
        lim = self.limits
        if not math.isnan(pitch_deg):
            self._pitch_target = clamp(pitch_deg, lim.pitch_min_deg, lim.pitch_max_deg)
            self._pitch_cmd_rate = None
        elif not math.isnan(pitch_rate_deg_s):
            self._pitch_cmd_rate = clamp(pitch_rate_deg_s, -lim.max_rate_deg_s, lim.max_rate_deg_s)
        earth = bool(
            flags & (GIMBAL_MANAGER_FLAGS_YAW_LOCK | GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME)
        ) and not (flags & GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME)
        if not math.isnan(yaw_deg):
            self._yaw_cmd_rate = None
            if earth:
                self._yaw_earth_target = wrap_180_deg(yaw_deg)
            else:
                self._yaw_earth_target = None
                self._yaw_target = clamp(wrap_180_deg(yaw_deg), lim.yaw_min_deg, lim.yaw_max_deg)
        elif not math.isnan(yaw_rate_deg_s):
            self._yaw_earth_target = None
            self._yaw_cmd_rate = clamp(yaw_rate_deg_s, -lim.max_rate_deg_s, lim.max_rate_deg_s)
        self.setpoints_applied += 1

    # ------------------------------------------------------------------ dynamics
    def step(self, dt_s: float, vehicle_yaw_deg: float) -> None:
        lim = self.limits
        self._vehicle_yaw_deg = vehicle_yaw_deg
        if self.shake is not None:
            self.shake.step(dt_s)
        if self._pitch_cmd_rate is not None:
            self._pitch_target = clamp(
                self._pitch_target + self._pitch_cmd_rate * dt_s, lim.pitch_min_deg, lim.pitch_max_deg
            )
        if self._yaw_cmd_rate is not None:
            self._yaw_target = clamp(
                self._yaw_target + self._yaw_cmd_rate * dt_s, lim.yaw_min_deg, lim.yaw_max_deg
            )
        if self._yaw_earth_target is not None:
            self._yaw_target = clamp(
                wrap_180_deg(self._yaw_earth_target - vehicle_yaw_deg), lim.yaw_min_deg, lim.yaw_max_deg
            )
        alpha = dt_s / lim.tau_s
        for axis in ("pitch", "yaw"):
            angle = getattr(self, f"{axis}_deg")
            target = self._pitch_target if axis == "pitch" else self._yaw_target
            rate = clamp((target - angle) / lim.tau_s, -lim.max_rate_deg_s, lim.max_rate_deg_s)
            if abs(rate * dt_s) > abs(target - angle) or alpha >= 1.0:
                new = target
            else:
                new = angle + rate * dt_s
            lo, hi = (
                (lim.pitch_min_deg, lim.pitch_max_deg)
                if axis == "pitch"
                else (lim.yaw_min_deg, lim.yaw_max_deg)
            )
            new = clamp(new, lo, hi)
            setattr(self, f"{axis}_rate_deg_s", (new - angle) / dt_s)
            setattr(self, f"{axis}_deg", new)

    @property
    def yaw_locked_to_earth(self) -> bool:
        return self._yaw_earth_target is not None

    @property
    def actual_pitch_deg(self) -> float:
        """Where the camera points in pitch: the stabilised angle plus the shake."""
        return self.pitch_deg + (self.shake.x[0] if self.shake is not None else 0.0)

    @property
    def actual_yaw_deg(self) -> float:
        return self.yaw_deg + (self.shake.x[1] if self.shake is not None else 0.0)

    @property
    def attitude(self) -> GimbalAttitude:
        """The actual attitude (with the shake), as the device measures and reports it."""
        sp, sy = (self.shake.v[0], self.shake.v[1]) if self.shake is not None else (0.0, 0.0)
        return GimbalAttitude(
            pitch_deg=self.actual_pitch_deg,
            yaw_deg=self.actual_yaw_deg,
            pitch_rate_deg_s=self.pitch_rate_deg_s + sp,
            yaw_rate_deg_s=self.yaw_rate_deg_s + sy,
            yaw_earth_deg=wrap_180_deg(self._vehicle_yaw_deg + self.actual_yaw_deg),
        )

    def quaternion(self) -> tuple[float, float, float, float]:
        """(w, x, y, z) for roll 0, pitch, yaw (vehicle frame) — what GIMBAL_DEVICE_ATTITUDE_STATUS carries."""
        return euler_to_quaternion(
            0.0, math.radians(self.actual_pitch_deg), math.radians(self.actual_yaw_deg)
        )


def quaternion_to_euler(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """(w, x, y, z) to ZYX Euler (roll, pitch, yaw) in radians."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw
