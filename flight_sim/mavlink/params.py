"""The parameter protocol: PARAM_REQUEST_LIST / _READ and PARAM_SET over the profile's parameter list.

The names, units and ranges are the profile's (:attr:`flight_sim.profiles.AutopilotProfile.params`);
this module binds each to where its value lives (the autopilot's limits, the follow-target input,
the profile) and encodes INT32 values the way the profile's stack does (bytewise or C cast).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as M

from flight_sim.autopilot import Autopilot
from flight_sim.mavlink.follow import FollowTargetInput
from flight_sim.mavlink.ids import SYSTEM_ID
from flight_sim.profiles import AutopilotProfile, FixedParam, LimitParam, ParamSpec, StateParam

if TYPE_CHECKING:
    from flight_sim.mavlink.server import VehicleMavlink

__all__ = ["Param", "ParamTable", "on_param_request_list", "on_param_request_read", "on_param_set"]


@dataclass
class Param:
    name: str
    kind: int  # MAV_PARAM_TYPE_REAL32 or _INT32
    get: Callable[[], float]
    set: Callable[[float], None] | None = None
    lo: float = -math.inf
    hi: float = math.inf


def _limit_param(spec: LimitParam, ap: Autopilot) -> Param:
    per_wire = 1.0 / spec.scale

    def get() -> float:
        v = getattr(ap.limits, spec.limit)
        return (v if spec.index is None else v[spec.index]) * spec.scale

    def set_(v: float) -> None:
        value = float(v) * per_wire
        if spec.index is not None:
            items = list(getattr(ap.limits, spec.limit))
            items[spec.index] = value
            value = tuple(items)
        ap.limits = replace(ap.limits, **{spec.limit: value})

    return Param(spec.name, M.MAV_PARAM_TYPE_REAL32, get, set_, spec.lo_wire, spec.hi_wire)


def _state_param(spec: StateParam, profile: AutopilotProfile, follow: FollowTargetInput) -> Param:
    kind = M.MAV_PARAM_TYPE_INT32 if spec.integer else M.MAV_PARAM_TYPE_REAL32
    bindings: dict[str, tuple[Callable[[], float], Callable[[float], None] | None]] = {
        "setpoint_timeout_s": (lambda: profile.setpoint_timeout_s, None),
        "sysid": (lambda: SYSTEM_ID, None),
        "follow_enabled": (lambda: follow.enabled, follow.set_enabled),
        "follow_sysid": (lambda: follow.sysid, follow.set_sysid),
    }
    get, set_ = bindings[spec.source]
    return Param(spec.name, kind, get, set_, spec.lo_wire, spec.hi_wire)


def _bind(spec: ParamSpec, ap: Autopilot, follow: FollowTargetInput) -> Param:
    if isinstance(spec, LimitParam):
        return _limit_param(spec, ap)
    if isinstance(spec, StateParam):
        return _state_param(spec, ap.profile, follow)
    assert isinstance(spec, FixedParam)
    return Param(spec.name, M.MAV_PARAM_TYPE_INT32, lambda: spec.value)


class ParamTable:
    """The vehicle's parameters in the profile's order (that order is PARAM_VALUE.param_index)."""

    def __init__(self, ap: Autopilot, follow: FollowTargetInput) -> None:
        self.bytewise = ap.profile.param_bytewise
        self.params = {p.name: p for p in (_bind(s, ap, follow) for s in ap.profile.params)}
        self.names = list(self.params)

    def wire_value(self, p: Param) -> float:
        v = p.get()
        if p.kind == M.MAV_PARAM_TYPE_INT32 and self.bytewise:
            return struct.unpack("<f", struct.pack("<i", int(v)))[0]
        return float(v)

    def from_wire(self, p: Param, value: float) -> float:
        if p.kind == M.MAV_PARAM_TYPE_INT32 and self.bytewise:
            return struct.unpack("<i", struct.pack("<f", value))[0]
        return value


def _param_id(msg) -> str:
    return msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")


def _send_param(vm: VehicleMavlink, link, p: Param) -> None:
    t = vm.params
    msg = vm.mav().param_value_encode(
        p.name.encode(), t.wire_value(p), p.kind, len(t.names), t.names.index(p.name)
    )
    vm.send(link, msg)


# --- message handlers (see flight_sim.mavlink.server.MESSAGE_HANDLERS)


def on_param_request_list(vm: VehicleMavlink, msg, link, src) -> None:
    if vm.for_us(msg.target_system, msg.target_component):
        for p in vm.params.params.values():
            _send_param(vm, link, p)


def on_param_request_read(vm: VehicleMavlink, msg, link, src) -> None:
    if not vm.for_us(msg.target_system, msg.target_component):
        return
    t = vm.params
    pid = _param_id(msg)
    if msg.param_index >= 0:
        if msg.param_index >= len(t.names):
            vm.statustext(f"param index {msg.param_index} out of range", key="param-index")
            return
        p = t.params[t.names[msg.param_index]]
    else:
        p = t.params.get(pid.rstrip("\x00"))
        if p is None:
            vm.statustext(f"unknown parameter {pid!r}", key=f"param-{pid}")
            return
    _send_param(vm, link, p)


def on_param_set(vm: VehicleMavlink, msg, link, src) -> None:
    if not vm.for_us(msg.target_system, msg.target_component):
        return
    pid = _param_id(msg)
    p = vm.params.params.get(pid.rstrip("\x00"))
    if p is None:
        vm.statustext(f"unknown parameter {pid!r}", key=f"param-{pid}")
        return
    value = vm.params.from_wire(p, msg.param_value)
    if p.set is None:
        vm.statustext(f"parameter {p.name} is read-only", key=f"ro-{p.name}")
    elif not math.isfinite(value) or not p.lo <= value <= p.hi:
        vm.statustext(f"{p.name}={value} out of range {p.lo}..{p.hi}", key=f"range-{p.name}")
    else:
        p.set(value)
    _send_param(vm, link, p)  # the reply carries the (possibly unchanged) value
