"""The gimbal manager (Gimbal Protocol v2), run by the autopilot as in PX4, for the gimbal device 154.

It keeps who is in control (primary / secondary, MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE) and turns
GIMBAL_MANAGER_SET_PITCHYAW / _SET_ATTITUDE and MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW into gimbal
setpoints. Whether control must be taken first is the autopilot profile's choice.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

from companion.mavlink_ids import COMPONENT_AUTOPILOT, MAV_RESULT_ACCEPTED
from flight_sim.autopilot import CommandRejected
from flight_sim.gimbal import quaternion_to_euler
from flight_sim.mavlink.ids import COMPONENT_GIMBAL

if TYPE_CHECKING:
    from flight_sim.mavlink.commands import CommandRequest
    from flight_sim.mavlink.server import VehicleMavlink

__all__ = [
    "GimbalManager",
    "do_gimbal_manager_configure",
    "do_gimbal_manager_pitchyaw",
    "on_gimbal_manager_set_attitude",
    "on_gimbal_manager_set_pitchyaw",
]

log = logging.getLogger(__name__)

_MANAGER_TARGETS = (0, COMPONENT_AUTOPILOT, COMPONENT_GIMBAL)
_DEVICE_IDS = (0.0, 1.0, float(COMPONENT_GIMBAL))  # "all", the first gimbal, its component id


class GimbalManager:
    """Who controls the gimbal (sysid, compid), and what was refused for lack of control."""

    def __init__(self, needs_control: bool) -> None:
        self.needs_control = needs_control
        self.primary_control = (0, 0)
        self.secondary_control = (0, 0)
        self.ignored_setpoints = 0

    def allowed(self, src: tuple[int, int]) -> bool:
        if not self.needs_control:
            return True
        return src == self.primary_control or src == self.secondary_control

    def configure(self, p, src: tuple[int, int]) -> None:
        """MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE params 1-4 (-1 keep, -2 me, -3 release if me)."""

        def resolve(sys_v: float, comp_v: float, current: tuple[int, int]) -> tuple[int, int]:
            for v in (sys_v, comp_v):
                if not math.isfinite(v) or v != int(v) or not -3 <= v <= 255:
                    raise CommandRejected(f"GIMBAL_MANAGER_CONFIGURE: bad id {v}")
            if sys_v == -1:
                return current
            if sys_v == -2:
                return src
            if sys_v == -3:
                return (0, 0) if current == src else current
            if sys_v < 0 or comp_v < 0:
                raise CommandRejected(f"GIMBAL_MANAGER_CONFIGURE: bad id pair {sys_v}/{comp_v}")
            return (int(sys_v), int(comp_v))

        primary = resolve(p[0], p[1], self.primary_control)
        secondary = resolve(p[2], p[3], self.secondary_control)
        self.primary_control, self.secondary_control = primary, secondary
        log.info("gimbal primary control %s, secondary %s", primary, secondary)


# --- message handlers (see flight_sim.mavlink.server.MESSAGE_HANDLERS)


def on_gimbal_manager_set_pitchyaw(vm: VehicleMavlink, msg, link, src) -> None:
    if not vm.for_us(msg.target_system, msg.target_component, _MANAGER_TARGETS):
        return
    if msg.gimbal_device_id not in (0, 1, COMPONENT_GIMBAL):
        return
    if not vm.gimbal_manager.allowed(src):
        vm.gimbal_manager.ignored_setpoints += 1
        vm.statustext(f"gimbal: {src[0]}/{src[1]} not in control, ignored", key="gimbal-control")
        return
    vals = [msg.pitch, msg.yaw, msg.pitch_rate, msg.yaw_rate]
    vm.gimbal.set_pitchyaw(*(math.degrees(v) for v in vals), flags=msg.flags)


def on_gimbal_manager_set_attitude(vm: VehicleMavlink, msg, link, src) -> None:
    if not vm.for_us(msg.target_system, msg.target_component, _MANAGER_TARGETS):
        return
    if not vm.gimbal_manager.allowed(src):
        vm.gimbal_manager.ignored_setpoints += 1
        return
    q = tuple(msg.q)
    if all(math.isfinite(v) for v in q):
        _, pitch, yaw = quaternion_to_euler(q)
        pitch_d, yaw_d = math.degrees(pitch), math.degrees(yaw)
    else:
        pitch_d = yaw_d = math.nan
    vm.gimbal.set_pitchyaw(
        pitch_d,
        yaw_d,
        math.degrees(msg.angular_velocity_y),
        math.degrees(msg.angular_velocity_z),
        msg.flags,
    )


# --- command handlers (see flight_sim.mavlink.commands.COMMANDS)


def do_gimbal_manager_pitchyaw(vm: VehicleMavlink, req: CommandRequest) -> int:
    p, src = req.params, req.src
    if p[6] not in _DEVICE_IDS and not math.isnan(p[6]):
        raise CommandRejected(f"no gimbal device {p[6]}")
    if not vm.gimbal_manager.allowed(src):
        raise CommandRejected(f"gimbal: {src[0]}/{src[1]} is not in control (CONFIGURE first)")
    for name, v in zip(("pitch", "yaw"), p[:2]):
        if not math.isnan(v) and not -180.0 <= v <= 180.0:
            raise CommandRejected(f"gimbal {name} {v} deg out of range -180..180")
    for name, v in zip(("pitch rate", "yaw rate"), p[2:4]):
        if not math.isnan(v) and not -1000.0 <= v <= 1000.0:
            raise CommandRejected(f"gimbal {name} {v} deg/s out of range")
    flags = 0 if math.isnan(p[4]) else int(p[4])
    vm.gimbal.set_pitchyaw(p[0], p[1], p[2], p[3], flags)
    return MAV_RESULT_ACCEPTED


def do_gimbal_manager_configure(vm: VehicleMavlink, req: CommandRequest) -> int:
    p = req.params
    if not (math.isnan(p[6]) or p[6] in _DEVICE_IDS):
        raise CommandRejected(f"no gimbal device {p[6]}")
    vm.gimbal_manager.configure(p, req.src)
    return MAV_RESULT_ACCEPTED
