"""The multirotor control cascade below the flight modes, run every physics step.

Position P -> velocity PI -> acceleration -> thrust vector and attitude -> attitude P -> body-rate P
-> quad-X mixer -> four rotor thrusts for :class:`flight_sim.dynamics.MultirotorDynamics`. Speed
and tilt limits are applied on the way. The flight modes (:mod:`flight_sim.autopilot`) choose the
position / velocity / yaw setpoints; this module turns them into thrusts and keeps only the
velocity integrator as state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from flight_sim.dynamics import GRAVITY_M_S2, AirframeParams, VehicleState
from flight_sim.numeric import clamp, wrap_pi

if TYPE_CHECKING:
    from flight_sim.autopilot import AutopilotLimits

__all__ = ["CascadeGains", "ControlCascade"]


@dataclass
class CascadeGains:
    pos_p: float = 1.0
    vel_p: float = 2.5
    vel_i: float = 0.6
    vel_i_max: float = 3.0
    att_p: float = 7.0
    yaw_p: float = 2.5
    rate_p: float = 14.0
    max_rate_rad_s: float = 3.5


class ControlCascade:
    """Setpoints in, rotor thrusts out, for one airframe."""

    def __init__(self, airframe: AirframeParams) -> None:
        self.airframe = airframe
        self.gains = CascadeGains()
        self._vel_int = [0.0, 0.0, 0.0]
        a = airframe
        rows = [[1.0] * 4, [], [], []]
        for x, y, spin in a.rotors:
            rows[1].append(-y * a.arm_xy_m)
            rows[2].append(x * a.arm_xy_m)
            rows[3].append(spin * a.yaw_torque_per_thrust_m)
        self._mix = np.linalg.inv(np.array(rows)).tolist()

    def reset(self) -> None:
        """Forget the velocity integrator (disarmed, on the ground, a new takeoff)."""
        self._vel_int = [0.0, 0.0, 0.0]

    def velocity_setpoint(
        self,
        state: VehicleState,
        pos_sp: tuple[float, float, float],
        vel_ff: tuple[float, float, float],
    ) -> list[float]:
        """Position P plus feed-forward."""
        return [
            vel_ff[0] + self.gains.pos_p * (pos_sp[0] - state.north_m),
            vel_ff[1] + self.gains.pos_p * (pos_sp[1] - state.east_m),
            vel_ff[2] + self.gains.pos_p * (pos_sp[2] - state.down_m),
        ]

    @staticmethod
    def limit_velocity(vel_sp: list[float], lim: AutopilotLimits) -> None:
        """Scale ``vel_sp`` (in place) into the horizontal and vertical speed limits."""
        vxy = math.hypot(vel_sp[0], vel_sp[1])
        vmax = lim.max_speed_xy_m_s
        if vxy > vmax:
            vel_sp[0] *= vmax / vxy
            vel_sp[1] *= vmax / vxy
        vel_sp[2] = clamp(vel_sp[2], -lim.max_speed_up_m_s, lim.max_speed_down_m_s)

    def thrusts(
        self,
        state: VehicleState,
        vel_sp: list[float],
        yaw_sp: float | None,
        yaw_rate_sp: float | None,
        lim: AutopilotLimits,
        dt: float,
    ) -> tuple[float, float, float, float]:
        """Velocity PI -> attitude -> rates -> torques -> mixer (yaw rate wins over a yaw angle)."""
        # --- velocity -> acceleration (PI)
        g = self.gains
        v = (state.v_north_m_s, state.v_east_m_s, state.v_down_m_s)
        acc = [0.0, 0.0, 0.0]
        for a in range(3):
            err = vel_sp[a] - v[a]
            self._vel_int[a] = clamp(self._vel_int[a] + err * dt * g.vel_i, -g.vel_i_max, g.vel_i_max)
            acc[a] = g.vel_p * err + self._vel_int[a]
        # --- acceleration -> thrust vector and attitude
        max_tilt = math.radians(lim.max_tilt_deg)
        fz = acc[2] - GRAVITY_M_S2  # desired specific force, down component (negative = up)
        fz = min(fz, -0.3 * GRAVITY_M_S2)
        max_h = -fz * math.tan(max_tilt)
        ah = math.hypot(acc[0], acc[1])
        if ah > max_h:
            acc[0] *= max_h / ah
            acc[1] *= max_h / ah
        yaw = state.yaw_rad
        cy, sy = math.cos(yaw), math.sin(yaw)
        fwd = cy * acc[0] + sy * acc[1]
        right = -sy * acc[0] + cy * acc[1]
        f_norm = math.sqrt(fwd * fwd + right * right + fz * fz)
        roll_sp = math.asin(clamp(right / f_norm, -1.0, 1.0))
        pitch_sp = math.atan2(-fwd, -fz)
        thrust_total = self.airframe.mass_kg * f_norm
        # tilt compensation: the body z axis is not yet where we want it
        tilt_cos = math.cos(state.roll_rad) * math.cos(state.pitch_rad)
        thrust_total /= max(tilt_cos, 0.6) / max(math.cos(roll_sp) * math.cos(pitch_sp), 0.6)

        # --- attitude -> body rates
        if yaw_rate_sp is None:
            assert yaw_sp is not None
            yaw_rate_sp = g.yaw_p * wrap_pi(yaw_sp - yaw)
        max_yr = math.radians(lim.max_yaw_rate_deg_s)
        yaw_rate_sp = clamp(yaw_rate_sp, -max_yr, max_yr)
        droll = g.att_p * (roll_sp - state.roll_rad)
        dpitch = g.att_p * (pitch_sp - state.pitch_rad)
        sphi, cphi = math.sin(state.roll_rad), math.cos(state.roll_rad)
        sth, cth = math.sin(state.pitch_rad), math.cos(state.pitch_rad)
        p_sp = droll - sth * yaw_rate_sp
        q_sp = cphi * dpitch + sphi * cth * yaw_rate_sp
        r_sp = -sphi * dpitch + cphi * cth * yaw_rate_sp
        mr = g.max_rate_rad_s
        p_sp, q_sp, r_sp = clamp(p_sp, -mr, mr), clamp(q_sp, -mr, mr), clamp(r_sp, -mr, mr)
        # --- rates -> torques
        af = self.airframe
        tx = af.ixx_kg_m2 * g.rate_p * (p_sp - state.roll_rate_rad_s)
        ty = af.iyy_kg_m2 * g.rate_p * (q_sp - state.pitch_rate_rad_s)
        tz = af.izz_kg_m2 * g.rate_p * 0.5 * (r_sp - state.yaw_rate_rad_s)
        # --- mixer
        u = (thrust_total, tx, ty, tz)
        m = self._mix
        return tuple(m[i][0] * u[0] + m[i][1] * u[1] + m[i][2] * u[2] + m[i][3] * u[3] for i in range(4))  # type: ignore[return-value]
