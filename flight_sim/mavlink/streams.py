"""Telemetry streams and message intervals (MAV_CMD_SET/GET_MESSAGE_INTERVAL), per link.

Each link has its own schedule on the physics-step grid of :class:`flight_sim.timebase.Timebase`:
a stream is due when its next step comes, and is then rescheduled one interval later.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as M

from companion.mavlink_ids import COMPONENT_AUTOPILOT, MAV_RESULT_ACCEPTED, MAV_RESULT_UNSUPPORTED
from flight_sim.autopilot import CommandRejected
from flight_sim.mavlink.encoders import ENCODERS, GIMBAL_HEARTBEAT
from flight_sim.mavlink.ids import COMPONENT_GIMBAL
from flight_sim.timebase import Timebase

if TYPE_CHECKING:
    from flight_sim.mavlink.commands import CommandRequest
    from flight_sim.mavlink.server import VehicleMavlink

__all__ = [
    "DEFAULT_STREAMS",
    "Stream",
    "StreamSchedule",
    "get_message_interval",
    "sender_component",
    "set_message_interval",
]

#: default telemetry streams: message id -> rate Hz (in this order on a step where several are due)
DEFAULT_STREAMS: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 25.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 25.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 25.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_GIMBAL_MANAGER_STATUS: 1.0,
    M.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS: 10.0,
}
#: streams the gimbal device sends itself; the autopilot sends every other one
_GIMBAL_DEVICE_STREAMS = frozenset({M.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS, GIMBAL_HEARTBEAT})


def sender_component(mid: int) -> int:
    """The component that sends stream ``mid``."""
    return COMPONENT_GIMBAL if mid in _GIMBAL_DEVICE_STREAMS else COMPONENT_AUTOPILOT


@dataclass
class Stream:
    msg_id: int
    compid: int
    interval_steps: int  # 0 = disabled
    next_step: int = 0


class StreamSchedule:
    """The streams of every link: the defaults plus what SET_MESSAGE_INTERVAL added."""

    def __init__(self, tb: Timebase, n_links: int) -> None:
        self.tb = tb
        self._links: list[dict[int, Stream]] = []
        for _ in range(n_links):
            streams = {
                mid: Stream(mid, sender_component(mid), self._default_steps(mid)) for mid in DEFAULT_STREAMS
            }
            streams[GIMBAL_HEARTBEAT] = Stream(GIMBAL_HEARTBEAT, COMPONENT_GIMBAL, tb.physics_hz)  # 1 Hz
            self._links.append(streams)

    def _default_steps(self, mid: int) -> int:
        hz = DEFAULT_STREAMS.get(mid)
        return self.tb.steps_for_interval_us(round(1e6 / hz)) if hz else 0

    def streams(self, link_index: int) -> dict[int, Stream]:
        return self._links[link_index]

    def due(self, link_index: int, step: int) -> list[Stream]:
        """The streams of one link due at ``step``, each rescheduled one interval on."""
        out = []
        for st in self._links[link_index].values():
            if st.interval_steps <= 0 or step < st.next_step:
                continue
            st.next_step = step + st.interval_steps
            out.append(st)
        return out

    def interval_us(self, link_index: int, mid: int) -> int:
        """MESSAGE_INTERVAL.interval_us: 0 = not a stream here, -1 = disabled."""
        st = self._links[link_index].get(mid)
        if st is None:
            return 0
        return -1 if st.interval_steps <= 0 else round(st.interval_steps * 1e6 / self.tb.physics_hz)

    def set_interval(self, link_index: int, mid: int, interval_us: float, now_step: int) -> None:
        """Apply SET_MESSAGE_INTERVAL (-1 disables, 0 restores the default); the message must be encodable."""
        streams = self._links[link_index]
        if mid not in streams:
            streams[mid] = Stream(mid, sender_component(mid), 0)
        st = streams[mid]
        if not math.isfinite(interval_us):
            raise CommandRejected(f"SET_MESSAGE_INTERVAL: bad interval {interval_us}")
        if interval_us == -1:
            st.interval_steps = 0
        elif interval_us == 0:
            st.interval_steps = self._default_steps(mid)
        elif interval_us < 0:
            raise CommandRejected(f"SET_MESSAGE_INTERVAL: negative interval {interval_us}")
        else:
            st.interval_steps = self.tb.steps_for_interval_us(int(interval_us))
        st.next_step = now_step


# --- command handlers (see flight_sim.mavlink.commands.COMMANDS; None = the handler sent its own ACK)


def set_message_interval(vm: VehicleMavlink, req: CommandRequest) -> int:
    p = req.params
    if not math.isfinite(p[0]) or p[0] != int(p[0]):
        raise CommandRejected(f"SET_MESSAGE_INTERVAL: bad message id {p[0]}")
    mid = int(p[0])
    if mid not in vm.streams.streams(req.link.index) and mid not in ENCODERS:
        return MAV_RESULT_UNSUPPORTED
    vm.streams.set_interval(req.link.index, mid, p[1], vm.vehicle.step_index)
    return MAV_RESULT_ACCEPTED


def get_message_interval(vm: VehicleMavlink, req: CommandRequest) -> int | None:
    p = req.params
    mid = int(p[0]) if math.isfinite(p[0]) else -1
    interval = vm.streams.interval_us(req.link.index, mid)
    vm.ack(req, MAV_RESULT_ACCEPTED)
    vm.send(req.link, vm.mav().message_interval_encode(max(mid, 0), interval), req.compid)
    return None
