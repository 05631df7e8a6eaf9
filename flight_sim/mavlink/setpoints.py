"""SET_POSITION_TARGET_LOCAL_NED in: validated and resolved to a local-NED :class:`Setpoint`.

Frames 1 (LOCAL_NED), 7 (LOCAL_OFFSET_NED), 8 (BODY_NED) and 9 (BODY_OFFSET_NED); position and/or
velocity (all three axes each), yaw or yaw rate. Acceleration and force setpoints are refused.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

from flight_sim.autopilot import Setpoint
from flight_sim.dynamics import VehicleState

if TYPE_CHECKING:
    from flight_sim.mavlink.server import VehicleMavlink

__all__ = ["on_set_position_target_local_ned", "resolve_setpoint"]

log = logging.getLogger(__name__)

# type_mask bits of SET_POSITION_TARGET_LOCAL_NED
_POS_BITS = 1 | 2 | 4
_VEL_BITS = 8 | 16 | 32
_ACC_BITS = 64 | 128 | 256
_FORCE_BIT = 512
_YAW_BIT = 1024
_YAW_RATE_BIT = 2048


def resolve_setpoint(msg, s: VehicleState) -> Setpoint:
    """The setpoint ``msg`` asks for, seen from the vehicle state ``s``; ValueError when it is unusable."""
    mask = msg.type_mask
    frame = msg.coordinate_frame
    if frame not in (1, 7, 8, 9):
        raise ValueError(f"frame {frame} unsupported (use 1, 7, 8 or 9)")
    if mask & _FORCE_BIT or (mask & _ACC_BITS) != _ACC_BITS:
        raise ValueError("acceleration/force setpoints are not supported")
    use_pos = (mask & _POS_BITS) != _POS_BITS
    use_vel = (mask & _VEL_BITS) != _VEL_BITS
    use_yaw = not mask & _YAW_BIT
    use_yaw_rate = not mask & _YAW_RATE_BIT
    if not use_pos and not use_vel:
        raise ValueError(f"type_mask {mask} sets neither position nor velocity")
    if (use_pos and (mask & _POS_BITS)) or (use_vel and (mask & _VEL_BITS)):
        raise ValueError(f"type_mask {mask} ignores only some position/velocity axes")
    values = {}
    for name, used in (
        ("x", use_pos), ("y", use_pos), ("z", use_pos),
        ("vx", use_vel), ("vy", use_vel), ("vz", use_vel),
        ("yaw", use_yaw), ("yaw_rate", use_yaw_rate),
    ):  # fmt: skip
        if used:
            v = float(getattr(msg, name))
            if not math.isfinite(v):
                raise ValueError(f"{name} is {v}")
            values[name] = v
    body = frame in (8, 9)
    cy, sy = math.cos(s.yaw_rad), math.sin(s.yaw_rad)

    def rot(x: float, y: float) -> tuple[float, float]:
        return (cy * x - sy * y, sy * x + cy * y) if body else (x, y)

    pos = vel = None
    if use_pos:
        n, e = rot(values["x"], values["y"])
        if frame == 1:
            pos = (n, e, values["z"])
        else:
            pos = (s.north_m + n, s.east_m + e, s.down_m + values["z"])
        if abs(pos[0]) > 1e5 or abs(pos[1]) > 1e5 or abs(pos[2]) > 1e4:
            raise ValueError(f"position {pos} is out of range")
    if use_vel:
        vn, ve = rot(values["vx"], values["vy"])
        vel = (vn, ve, values["vz"])
        if math.hypot(*vel) > 100.0:
            raise ValueError(f"velocity {vel} is out of range")
    yaw = None
    if use_yaw:
        yaw = values["yaw"] + (s.yaw_rad if body else 0.0)
    yaw_rate = values.get("yaw_rate") if use_yaw_rate else None
    return Setpoint(s.t_ns, position_ned_m=pos, velocity_ned_m_s=vel, yaw_rad=yaw, yaw_rate_rad_s=yaw_rate)


# --- message handler (see flight_sim.mavlink.server.MESSAGE_HANDLERS)


def on_set_position_target_local_ned(vm: VehicleMavlink, msg, link, src) -> None:
    if not vm.for_us(msg.target_system, msg.target_component):
        return
    try:
        sp = resolve_setpoint(msg, vm.state)
    except ValueError as exc:
        vm.rejected_setpoints += 1
        vm.ap.setpoints_rejected += 1
        log.debug("SET_POSITION_TARGET_LOCAL_NED from %s/%s rejected: %s", *src, exc)
        vm.statustext(f"setpoint rejected: {exc}", key=f"setpoint-{exc}")
        return
    vm.ap.submit_setpoint(sp)
