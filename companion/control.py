"""Control laws: gimbal visual servoing and vehicle following, from a predicted box.

Conventions: angles in the body frame, gimbal pitch negative = down, yaw positive = right
(clockwise seen from above, like NED yaw). Velocities are MAV_FRAME_BODY_NED: forward, right, down.

Gimbal servoing
    The pixel error of the predicted box centre becomes an angular error through the intrinsics:
    ``e_yaw = atan((u - cx) / fx)``, ``e_pitch = -atan((v - cy) / fy)``. In ``rate`` mode the gimbal
    rate is ``Kp e + Ki ∫e + Kff ω``, where ``ω`` is the target's angular velocity in the image
    forecast by the predictor (the difference of two forecasts ``ff_dt_s`` apart); rates and the
    integral are limited and a rate that pushes past an angle limit is zeroed. In ``angle`` mode the
    setpoint is the current angle plus ``Ka e`` (plus ``Kff ω`` times the lead), clamped to the
    angle limits.

Vehicle following
    Range to the target from the camera's depression below the horizon and the height above ground
    (``d = h / tan δ``) when the depression is large enough, else from the box height and an
    assumed target height (``d = fy H / h_px``). Forward speed ``Kd (d - d*)`` holds the stand-off
    distance; yaw rate ``Kψ (gimbal yaw + e_yaw)`` turns the body onto the target's bearing. The
    vertical speed only acts to keep the altitude inside the band. Limits are applied afterwards by
    :class:`companion.safety.Limiter`.

    A pure P law on range lags a moving target by ``v / Kd`` (20 m at 8 m/s with ``Kd = 0.4``), so
    the speed along the line of sight carries a feed-forward of the target's own ground speed along
    it: ``v_los = Kff_t v_t + Kd (d - d*)`` with ``v_t = v_own · los + ḋ``, the vehicle's velocity
    component towards the target (telemetry, NED) plus the range rate (finite differences of the
    range estimate, low-pass filtered with time constant ``range_rate_tau_s``). ``v_los`` is put
    into the body frame along the target's bearing (forward and right components).

    With ``feed_forward: world`` the whole ground velocity of the target (both components, from
    :mod:`companion.target_state`'s world-frame filter) is fed forward instead, rotated into the
    body frame by the vehicle's yaw: ``v = Kff_t R(-ψ) v_t + Kd (d - d*) los``. Through a turn the
    target's velocity across the line of sight is followed at once, not only after the bearing
    error has built up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from companion.wire import CameraIntrinsics
from pvtpp.fieldchecks import require_in_range, require_non_negative, require_positive
from pvtpp.types import Box

__all__ = [
    "FollowConfig",
    "GimbalConfig",
    "GimbalController",
    "GimbalSetpoint",
    "GimbalState",
    "TargetEstimate",
    "VehicleFollower",
    "VelocitySetpoint",
    "angular_error_rad",
]


@dataclass(frozen=True)
class GimbalSetpoint:
    """``mode='rate'``: rates used, angles ignored; ``mode='angle'``: angles used, rates ignored."""

    mode: Literal["rate", "angle"]
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    pitch_rate_rad_s: float = 0.0
    yaw_rate_rad_s: float = 0.0

    def used_values(self) -> tuple[float, ...]:
        if self.mode == "rate":
            return (self.pitch_rate_rad_s, self.yaw_rate_rad_s)
        return (self.pitch_rad, self.yaw_rad)


@dataclass(frozen=True)
class VelocitySetpoint:
    """Body-frame velocity (MAV_FRAME_BODY_NED) and yaw rate."""

    forward_m_s: float
    right_m_s: float
    down_m_s: float
    yaw_rate_rad_s: float

    @classmethod
    def zero(cls) -> VelocitySetpoint:
        return cls(0.0, 0.0, 0.0, 0.0)

    def values(self) -> tuple[float, float, float, float]:
        return (self.forward_m_s, self.right_m_s, self.down_m_s, self.yaw_rate_rad_s)


@dataclass(frozen=True)
class GimbalState:
    """Gimbal angles relative to the vehicle body, degrees."""

    pitch_deg: float
    yaw_deg: float


@dataclass
class GimbalConfig:
    mode: Literal["rate", "angle"] = "rate"
    kp_per_s: float = 3.0  # rate mode: rad/s per rad of error
    ki_per_s2: float = 0.3
    kff: float = 1.0  # feed-forward gain on the forecast image angular velocity
    k_angle: float = 0.8  # angle mode: fraction of the error added per setpoint
    ff_dt_s: float = 0.05  # spacing of the two forecasts used for the feed-forward
    ff_tau_s: float = 0.1  # low-pass time constant of the feed-forward rate (0 = unfiltered)
    max_rate_deg_s: float = 60.0
    integral_limit_deg: float = 10.0
    pitch_min_deg: float = -90.0
    pitch_max_deg: float = 20.0
    yaw_min_deg: float = -170.0
    yaw_max_deg: float = 170.0
    # while COASTING, servo on the world-frame target's predicted bearing (companion.target_state)
    # instead of the predictor's box
    coast_slew: bool = False

    def __post_init__(self) -> None:
        require_positive(self, "max_rate_deg_s", "ff_dt_s", where="gimbal")
        require_non_negative(
            self, "kp_per_s", "ki_per_s2", "kff", "k_angle", "ff_tau_s", "integral_limit_deg", where="gimbal"
        )
        require_in_range(self, "pitch_min_deg", -180.0, 180.0, where="gimbal")
        require_in_range(self, "pitch_max_deg", -180.0, 180.0, where="gimbal")
        require_in_range(self, "yaw_min_deg", -360.0, 360.0, where="gimbal")
        require_in_range(self, "yaw_max_deg", -360.0, 360.0, where="gimbal")
        if not (self.pitch_min_deg < self.pitch_max_deg and self.yaw_min_deg < self.yaw_max_deg):
            raise ValueError("gimbal: each *_min_deg must be below its *_max_deg")


def angular_error_rad(box: Box, intr: CameraIntrinsics) -> tuple[float, float]:
    """(pitch error, yaw error) of the box centre from the optical axis, radians."""
    e_yaw = math.atan((box.cx_px - intr.cx_px) / intr.fx_px)
    e_pitch = -math.atan((box.cy_px - intr.cy_px) / intr.fy_px)
    return e_pitch, e_yaw


def _clamp(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


class GimbalController:
    def __init__(self, config: GimbalConfig | None = None) -> None:
        self.config = config or GimbalConfig()
        self.reset()

    def reset(self) -> None:
        self._i_pitch = 0.0
        self._i_yaw = 0.0
        self._w_p: float | None = None  # filtered feed-forward rates (rad/s)
        self._w_y: float | None = None

    def update(
        self,
        box: Box,
        box_later: Box | None,
        intr: CameraIntrinsics,
        state: GimbalState,
        dt_s: float,
        body_yaw_rate_rad_s: float = 0.0,
    ) -> GimbalSetpoint:
        """``body_yaw_rate_rad_s``: how fast the vehicle body itself turns (the yaw rate it was
        commanded). The gimbal's angles are relative to the body, so the body's own turn already
        moves the camera and is taken off the target's forecast angular rate."""
        c = self.config
        e_p, e_y = angular_error_rad(box, intr)
        w_p = w_y = 0.0
        if box_later is not None and c.ff_dt_s > 0:
            l_p, l_y = angular_error_rad(box_later, intr)
            raw_p, raw_y = (l_p - e_p) / c.ff_dt_s, (l_y - e_y) / c.ff_dt_s - body_yaw_rate_rad_s
            if self._w_p is None or self._w_y is None or c.ff_tau_s <= 0:
                self._w_p, self._w_y = raw_p, raw_y
            else:
                a = dt_s / (c.ff_tau_s + dt_s)
                self._w_p += a * (raw_p - self._w_p)
                self._w_y += a * (raw_y - self._w_y)
            w_p, w_y = self._w_p, self._w_y
        pitch = math.radians(state.pitch_deg)
        yaw = math.radians(state.yaw_deg)
        p_lo, p_hi = math.radians(c.pitch_min_deg), math.radians(c.pitch_max_deg)
        y_lo, y_hi = math.radians(c.yaw_min_deg), math.radians(c.yaw_max_deg)
        if c.mode == "angle":
            lead = c.ff_dt_s
            return GimbalSetpoint(
                "angle",
                pitch_rad=_clamp(pitch + c.k_angle * e_p + c.kff * w_p * lead, p_lo, p_hi),
                yaw_rad=_clamp(yaw + c.k_angle * e_y + c.kff * w_y * lead, y_lo, y_hi),
            )
        i_lim = math.radians(c.integral_limit_deg)
        self._i_pitch = _clamp(self._i_pitch + e_p * dt_s, -i_lim, i_lim)
        self._i_yaw = _clamp(self._i_yaw + e_y * dt_s, -i_lim, i_lim)
        r_max = math.radians(c.max_rate_deg_s)
        r_p = _clamp(c.kp_per_s * e_p + c.ki_per_s2 * self._i_pitch + c.kff * w_p, -r_max, r_max)
        r_y = _clamp(c.kp_per_s * e_y + c.ki_per_s2 * self._i_yaw + c.kff * w_y, -r_max, r_max)
        if (pitch <= p_lo and r_p < 0) or (pitch >= p_hi and r_p > 0):
            r_p = 0.0
        if (yaw <= y_lo and r_y < 0) or (yaw >= y_hi and r_y > 0):
            r_y = 0.0
        return GimbalSetpoint("rate", pitch_rate_rad_s=r_p, yaw_rate_rad_s=r_y)


@dataclass
class FollowConfig:
    enabled: bool = True
    standoff_m: float = 12.0
    range_method: Literal["auto", "depression", "box"] = "auto"
    min_depression_deg: float = 8.0  # below this, "auto" uses the box size
    target_height_m: float = 1.7  # assumed real height of the target, for the box method
    kp_range_per_s: float = 0.4
    kp_yaw_per_s: float = 1.2
    # feed-forward gain on the target's ground speed along the line of sight (own velocity towards
    # the target + filtered range rate); 0 = pure P on range (lags a moving target by v / kp)
    target_speed_ff: float = 1.0
    range_rate_tau_s: float = 0.5  # low-pass time constant of the range-rate estimate
    range_rate_max_gap_s: float = 1.0  # a longer gap between estimates restarts the estimate
    # what is fed forward: "range-rate" (the target's speed along the line of sight, above) or
    # "world" (the target's full ground velocity from companion.target_state, put into the body
    # frame; the range-rate feed-forward stands in until the world estimate has world_min_fixes)
    feed_forward: Literal["range-rate", "world"] = "range-rate"
    world_min_fixes: int = 5

    def __post_init__(self) -> None:
        require_positive(
            self,
            "standoff_m",
            "target_height_m",
            "kp_range_per_s",
            "kp_yaw_per_s",
            "range_rate_max_gap_s",
            "world_min_fixes",
            where="follow",
        )
        require_non_negative(self, "target_speed_ff", "range_rate_tau_s", where="follow")
        require_in_range(self, "min_depression_deg", 0.0, 90.0, where="follow")


@dataclass(frozen=True)
class TargetEstimate:
    """Where the controller thinks the target is, relative to the vehicle (horizontal)."""

    range_m: float
    bearing_body_rad: float  # from the body's forward axis, positive right
    method: str


class VehicleFollower:
    def __init__(self, config: FollowConfig | None = None) -> None:
        self.config = config or FollowConfig()
        self.reset()

    def reset(self) -> None:
        """Forget the range-rate history (a new track, or the estimate was interrupted)."""
        self._t_prev_s: float | None = None
        self._range_prev_m = math.nan
        self._method_prev = ""
        self.range_rate_m_s: float | None = None  # filtered; None until two estimates were seen
        self.target_speed_los_m_s: float | None = None  # the last feed-forward speed estimate

    def estimate(
        self,
        box: Box,
        intr: CameraIntrinsics,
        gimbal: GimbalState,
        height_agl_m: float,
        vehicle_pitch_deg: float = 0.0,
    ) -> TargetEstimate | None:
        c = self.config
        e_p, e_y = angular_error_rad(box, intr)
        depression = -(math.radians(gimbal.pitch_deg + vehicle_pitch_deg) + e_p)
        bearing = math.radians(gimbal.yaw_deg) + e_y
        use_depr = c.range_method == "depression" or (
            c.range_method == "auto" and depression > math.radians(c.min_depression_deg)
        )
        if use_depr:
            if depression <= 1e-3 or not math.isfinite(height_agl_m) or height_agl_m <= 0:
                return None
            return TargetEstimate(height_agl_m / math.tan(depression), bearing, "depression")
        if box.h_px <= 0:
            return None
        return TargetEstimate(intr.fy_px * c.target_height_m / box.h_px, bearing, "box")

    def _update_range_rate(self, est: TargetEstimate, t_s: float) -> None:
        c = self.config
        prev_t, prev_r, prev_m = self._t_prev_s, self._range_prev_m, self._method_prev
        if prev_t is not None and t_s <= prev_t:
            return  # same instant (or clock went back): nothing new to differentiate
        self._t_prev_s, self._range_prev_m, self._method_prev = t_s, est.range_m, est.method
        # restart after a gap, and across a change of method (the two disagree by a bias)
        if prev_t is None or t_s - prev_t > c.range_rate_max_gap_s or est.method != prev_m:
            self.range_rate_m_s = None
            return
        dt = t_s - prev_t
        raw = (est.range_m - prev_r) / dt
        if self.range_rate_m_s is None:
            self.range_rate_m_s = raw
        else:
            self.range_rate_m_s += dt / (c.range_rate_tau_s + dt) * (raw - self.range_rate_m_s)

    def update(
        self,
        estimate: TargetEstimate | None,
        t_s: float | None = None,
        own_velocity_ne_m_s: tuple[float, float] | None = None,
        yaw_rad: float | None = None,
        target_velocity_ne_m_s: tuple[float, float] | None = None,
    ) -> VelocitySetpoint:
        """The body-frame velocity setpoint for one control step at clock time ``t_s``.

        The target-speed feed-forward needs ``t_s`` (for the range rate), the vehicle's horizontal
        NED velocity and its yaw; without them (or while the range rate is unknown) only the P term
        acts. With ``feed_forward: world`` and ``target_velocity_ne_m_s`` (the target's ground
        velocity, NED), that velocity in the body frame is fed forward whole instead (the P term on
        range still acts along the line of sight).
        """
        c = self.config
        if not c.enabled or estimate is None or not math.isfinite(estimate.range_m):
            self.reset()
            return VelocitySetpoint.zero()
        v_los = c.kp_range_per_s * (estimate.range_m - c.standoff_m)
        self.target_speed_los_m_s = None
        if t_s is not None and math.isfinite(t_s):
            self._update_range_rate(estimate, t_s)
        if (
            c.target_speed_ff > 0
            and self.range_rate_m_s is not None
            and own_velocity_ne_m_s is not None
            and yaw_rad is not None
            and all(math.isfinite(v) for v in (*own_velocity_ne_m_s, yaw_rad))
        ):
            los = yaw_rad + estimate.bearing_body_rad
            v_own = own_velocity_ne_m_s[0] * math.cos(los) + own_velocity_ne_m_s[1] * math.sin(los)
            self.target_speed_los_m_s = v_own + self.range_rate_m_s
            v_los += c.target_speed_ff * self.target_speed_los_m_s
        b = estimate.bearing_body_rad
        yaw_rate = c.kp_yaw_per_s * b
        world = (
            c.feed_forward == "world"
            and target_velocity_ne_m_s is not None
            and yaw_rad is not None
            and all(math.isfinite(v) for v in (*target_velocity_ne_m_s, yaw_rad))
        )
        if not world:
            return VelocitySetpoint(v_los * math.cos(b), v_los * math.sin(b), 0.0, yaw_rate)
        assert target_velocity_ne_m_s is not None and yaw_rad is not None
        v_p = c.kp_range_per_s * (estimate.range_m - c.standoff_m)
        vn, ve = target_velocity_ne_m_s
        cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
        fwd = c.target_speed_ff * (vn * cy + ve * sy) + v_p * math.cos(b)
        right = c.target_speed_ff * (-vn * sy + ve * cy) + v_p * math.sin(b)
        return VelocitySetpoint(fwd, right, 0.0, yaw_rate)
