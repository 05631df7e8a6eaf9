"""A MAVLink command's seven parameters, read from COMMAND_LONG or COMMAND_INT, and the checks a
command handler runs on them before using one.

COMMAND_INT carries params 5 and 6 as the int32 fields ``x`` / ``y``, scaled by the frame
(MAVLink common.xml, COMMAND_INT): latitude / longitude in degrees * 1e7 in the global frames,
metres * 1e4 in the local ones; in any other frame (MAV_FRAME_MISSION, the frame of commands that
carry no position, such as the camera's) the integer is the value itself. INT32_MAX means "not
set" and reads as NaN, as NaN does in a float param. Params 1-4 and 7 (``z``) are floats in both.

Nothing here trusts a parameter: a handler asks :func:`whole_number` for an id or an enum value,
which refuses NaN, infinities, fractions and anything outside the range it names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

__all__ = ["GLOBAL_FRAMES", "INT32_MAX", "LOCAL_FRAMES", "CommandParams", "command_params", "whole_number"]

#: MAV_FRAME_GLOBAL, _GLOBAL_RELATIVE_ALT, _GLOBAL_INT, _GLOBAL_RELATIVE_ALT_INT, _GLOBAL_TERRAIN_ALT(_INT)
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
#: MAV_FRAME_LOCAL_NED, _LOCAL_ENU, _LOCAL_OFFSET_NED, _BODY_NED, _BODY_OFFSET_NED, _BODY_FRD, _LOCAL_FRD, _LOCAL_FLU
LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 12, 20, 21})
INT32_MAX = 2**31 - 1


@dataclass(frozen=True)
class CommandParams:
    """One command as a handler sees it, whichever message carried it."""

    command: int
    params: tuple[float, float, float, float, float, float, float]  # param1 .. param7
    source_system: int
    source_component: int
    target_system: int
    target_component: int
    form: Literal["COMMAND_LONG", "COMMAND_INT"]


def _int_param(value: int, frame: int) -> float:
    if value == INT32_MAX:
        return math.nan
    if frame in GLOBAL_FRAMES:
        return value / 1e7
    if frame in LOCAL_FRAMES:
        return value / 1e4
    return float(value)


def command_params(msg) -> CommandParams:
    """The command in a pymavlink COMMAND_LONG or COMMAND_INT (ValueError for any other message)."""
    mtype = msg.get_type()
    if mtype == "COMMAND_LONG":
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
    elif mtype == "COMMAND_INT":
        x, y = _int_param(msg.x, msg.frame), _int_param(msg.y, msg.frame)
        p = (msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z)
    else:
        raise ValueError(f"{mtype} is not a command")
    return CommandParams(
        int(msg.command),
        tuple(float(v) for v in p),
        msg.get_srcSystem(),
        msg.get_srcComponent(),
        int(msg.target_system),
        int(msg.target_component),
        mtype,
    )


def whole_number(value: float, lo: int, hi: int) -> int | None:
    """``value`` as an int when it is a finite whole number in ``lo..hi``; None otherwise."""
    if not math.isfinite(value) or value != math.floor(value) or not lo <= value <= hi:
        return None
    return int(value)
