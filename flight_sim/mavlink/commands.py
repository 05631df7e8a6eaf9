"""Command id -> handler: COMMAND_LONG and COMMAND_INT, each answered with one COMMAND_ACK.

A handler takes the server and a :class:`CommandRequest` and returns the MAV_RESULT to acknowledge
with, or None when it sent its own ACK (before the message it answers with, as PX4 does). It may raise
:class:`flight_sim.autopilot.CommandRejected` (its result and a STATUSTEXT) or ValueError (DENIED).
Adding a command means one handler and one entry in :data:`COMMANDS`. The gimbal device
(component 154) answers only the commands in :data:`GIMBAL_DEVICE_COMMANDS`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as M

from companion.mavlink_ids import (
    COMPONENT_AUTOPILOT,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
)
from flight_sim.autopilot import CommandRejected, FlightMode
from flight_sim.mavlink.encoders import GIMBAL_HEARTBEAT, encode
from flight_sim.mavlink.gimbal_manager import do_gimbal_manager_configure, do_gimbal_manager_pitchyaw
from flight_sim.mavlink.ids import COMPONENT_GIMBAL, SYSTEM_ID
from flight_sim.mavlink.link import MavlinkLink
from flight_sim.mavlink.streams import get_message_interval, set_message_interval
from pvtpp.geo import ne_from_geodetic

if TYPE_CHECKING:
    from flight_sim.mavlink.server import VehicleMavlink

__all__ = [
    "COMMANDS",
    "GIMBAL_DEVICE_COMMANDS",
    "CommandHandler",
    "CommandRequest",
    "on_command_int",
    "on_command_long",
]


@dataclass(frozen=True)
class CommandRequest:
    """One command addressed to us: params 1-7 (COMMAND_INT's x/y as degrees), who sent it, to whom."""

    command: int
    params: Sequence[float]
    link: MavlinkLink
    src: tuple[int, int]
    compid: int  # the component that answers: the autopilot or the gimbal device
    is_int: bool


CommandHandler = Callable[["VehicleMavlink", CommandRequest], "int | None"]

_ARM_FORCE_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2: disarm even in the air


def _arm_disarm(vm: VehicleMavlink, req: CommandRequest) -> int:
    p = req.params
    if p[0] == 1.0:
        vm.ap.arm(vm.state)
    elif p[0] == 0.0:
        vm.ap.disarm(vm.state, force=p[1] == _ARM_FORCE_MAGIC)
    else:
        raise CommandRejected(f"arm/disarm param1 must be 0 or 1, got {p[0]}")
    return MAV_RESULT_ACCEPTED


def _set_mode(vm: VehicleMavlink, req: CommandRequest) -> int:
    p = req.params
    base = p[0]
    if not math.isfinite(base) or not int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        raise CommandRejected(f"DO_SET_MODE: base mode {base} without CUSTOM_MODE_ENABLED")
    try:
        custom = vm.profile.custom_mode_from_command(p)
    except ValueError as exc:
        raise CommandRejected(str(exc)) from None
    mode = vm.profile.mode_for(custom)
    if mode is FlightMode.FOLLOW and vm.profile.follow_gated_by_params and not vm.follow.enabled:
        raise CommandRejected("FOLLOW refused: FOLL_ENABLE is 0")
    if mode is None:
        raise CommandRejected(f"DO_SET_MODE: mode {custom:#x} is not supported by this simulator")
    if mode is FlightMode.TAKEOFF:
        vm.ap.takeoff(vm.state, None)
    else:
        vm.ap.set_mode(mode, vm.state)
    return MAV_RESULT_ACCEPTED


def _takeoff(vm: VehicleMavlink, req: CommandRequest) -> int:
    alt = req.params[6]
    if math.isnan(alt):
        rel = None
    elif vm.profile.takeoff_alt_is_amsl:
        rel = alt - vm.vehicle.config.home.alt_amsl_m
    else:
        rel = alt
    vm.ap.takeoff(vm.state, rel)
    return MAV_RESULT_ACCEPTED


def _land(vm: VehicleMavlink, req: CommandRequest) -> int:
    vm.ap.land(vm.state)
    return MAV_RESULT_ACCEPTED


def _return_to_launch(vm: VehicleMavlink, req: CommandRequest) -> int:
    vm.ap.set_mode(FlightMode.RTL, vm.state)
    return MAV_RESULT_ACCEPTED


def _loiter_unlimited(vm: VehicleMavlink, req: CommandRequest) -> int:
    if not vm.ap.armed:
        raise CommandRejected("hold refused: not armed")
    vm.ap.set_mode(FlightMode.HOLD, vm.state)
    return MAV_RESULT_ACCEPTED


def _change_speed(vm: VehicleMavlink, req: CommandRequest) -> int:
    if req.params[1] != -1.0:  # -1 = no change
        vm.ap.set_max_speed(req.params[1])
    return MAV_RESULT_ACCEPTED


def _reposition(vm: VehicleMavlink, req: CommandRequest) -> int:
    lat, lon, alt = req.params[4], req.params[5], req.params[6]
    if not req.is_int:
        raise CommandRejected("DO_REPOSITION must be sent as COMMAND_INT", MAV_RESULT_UNSUPPORTED)
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise CommandRejected(f"DO_REPOSITION: bad position {lat}, {lon}")
    h = vm.vehicle.config.home
    north, east = ne_from_geodetic(lat, lon, h.lat_deg, h.lon_deg)
    down = vm.state.down_m if math.isnan(alt) else h.alt_amsl_m - alt
    vm.ap.reposition(vm.state, north, east, down)
    return MAV_RESULT_ACCEPTED


#: what the gimbal device sends when asked (message id 0 = its own HEARTBEAT)
_GIMBAL_DEVICE_MESSAGES = (
    M.MAVLINK_MSG_ID_GIMBAL_DEVICE_INFORMATION,
    M.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS,
    M.MAVLINK_MSG_ID_HEARTBEAT,
)


def _send_requested(vm: VehicleMavlink, req: CommandRequest, mid: int) -> int | None:
    gimbal = req.compid == COMPONENT_GIMBAL
    if gimbal and mid not in _GIMBAL_DEVICE_MESSAGES:
        return MAV_RESULT_UNSUPPORTED
    msg = encode(vm, GIMBAL_HEARTBEAT if (gimbal and mid == M.MAVLINK_MSG_ID_HEARTBEAT) else mid)
    if msg is None:
        return MAV_RESULT_UNSUPPORTED
    vm.ack(req, MAV_RESULT_ACCEPTED)  # ack first, then the message (as PX4)
    vm.send(req.link, msg, req.compid)
    return None


def _request_message(vm: VehicleMavlink, req: CommandRequest) -> int | None:
    p = req.params
    if not math.isfinite(p[0]) or p[0] != int(p[0]) or p[0] < 0:
        raise CommandRejected(f"REQUEST_MESSAGE: bad message id {p[0]}")
    return _send_requested(vm, req, int(p[0]))


def _request_autopilot_capabilities(vm: VehicleMavlink, req: CommandRequest) -> int | None:
    return _send_requested(vm, req, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)


def _get_home_position(vm: VehicleMavlink, req: CommandRequest) -> int | None:
    return _send_requested(vm, req, M.MAVLINK_MSG_ID_HOME_POSITION)


COMMANDS: dict[int, CommandHandler] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    M.MAV_CMD_DO_SET_MODE: _set_mode,
    M.MAV_CMD_NAV_TAKEOFF: _takeoff,
    M.MAV_CMD_NAV_LAND: _land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: _return_to_launch,
    M.MAV_CMD_NAV_LOITER_UNLIM: _loiter_unlimited,
    M.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
    M.MAV_CMD_DO_REPOSITION: _reposition,
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _request_autopilot_capabilities,
    M.MAV_CMD_GET_HOME_POSITION: _get_home_position,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: get_message_interval,
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: do_gimbal_manager_pitchyaw,
    M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE: do_gimbal_manager_configure,
}

GIMBAL_DEVICE_COMMANDS = frozenset(
    {
        M.MAV_CMD_REQUEST_MESSAGE,
        M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
        M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
        M.MAV_CMD_SET_MESSAGE_INTERVAL,
    }
)


def _run(vm: VehicleMavlink, req: CommandRequest) -> int | None:
    if req.compid == COMPONENT_GIMBAL and req.command not in GIMBAL_DEVICE_COMMANDS:
        return MAV_RESULT_UNSUPPORTED
    handler = COMMANDS.get(req.command)
    return MAV_RESULT_UNSUPPORTED if handler is None else handler(vm, req)


def _dispatch(vm: VehicleMavlink, cmd: int, params, tsys: int, tcomp: int, link, src, is_int: bool) -> None:
    if tsys not in (0, SYSTEM_ID) or tcomp not in (0, COMPONENT_AUTOPILOT, COMPONENT_GIMBAL):
        return
    compid = COMPONENT_GIMBAL if tcomp == COMPONENT_GIMBAL else COMPONENT_AUTOPILOT
    req = CommandRequest(cmd, params, link, src, compid, is_int)
    try:
        result = _run(vm, req)
    except CommandRejected as exc:
        vm.statustext(str(exc), key=f"cmd-{cmd}")
        result = exc.result
    except (ValueError, OverflowError) as exc:
        vm.statustext(f"command {cmd} rejected: {exc}", key=f"cmd-{cmd}")
        result = MAV_RESULT_DENIED
    if result is not None:
        vm.ack(req, result)


# --- message handlers (see flight_sim.mavlink.server.MESSAGE_HANDLERS)


def on_command_long(vm: VehicleMavlink, msg, link, src) -> None:
    params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
    _dispatch(vm, msg.command, params, msg.target_system, msg.target_component, link, src, is_int=False)


def on_command_int(vm: VehicleMavlink, msg, link, src) -> None:
    params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x / 1e7, msg.y / 1e7, msg.z]
    _dispatch(vm, msg.command, params, msg.target_system, msg.target_component, link, src, is_int=True)
