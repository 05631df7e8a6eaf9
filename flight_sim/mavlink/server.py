"""MAVLink protocol logic of the simulated autopilot and gimbal, over one or more links.

:class:`VehicleMavlink` answers what MAVSDK, MAVProxy and QGC ask for (HEARTBEAT 1 Hz from both
components, AUTOPILOT_VERSION, HOME_POSITION, PING, TIMESYNC, SET/GET_MESSAGE_INTERVAL, a minimal
parameter protocol, a COMMAND_ACK with a real result for every command addressed to it), streams
telemetry on the simulated-time grid, and turns SET_POSITION_TARGET_LOCAL_NED and Gimbal Protocol v2
messages into autopilot/gimbal setpoints. It reads time only from the vehicle state; in lockstep
runs its output is a pure function of the scenario, the seed and the messages it received.

Every received message goes through one table, :data:`MESSAGE_HANDLERS` (message type -> handler
``(server, msg, link, (sysid, compid))``); commands through :data:`flight_sim.mavlink.commands.COMMANDS`,
messages out through :data:`flight_sim.mavlink.encoders.ENCODERS`.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Callable

from pymavlink.dialects.v20 import common as M

from companion.mavlink_ids import COMPONENT_AUTOPILOT
from flight_sim.dynamics import VehicleState
from flight_sim.mavlink import commands, follow, gimbal_manager, mission, params, setpoints
from flight_sim.mavlink.commands import CommandRequest
from flight_sim.mavlink.encoders import encode
from flight_sim.mavlink.follow import FollowTargetInput
from flight_sim.mavlink.gimbal_manager import GimbalManager
from flight_sim.mavlink.ids import OWN_COMPONENTS, SYSTEM_ID
from flight_sim.mavlink.link import MavlinkLink
from flight_sim.mavlink.params import ParamTable
from flight_sim.mavlink.streams import StreamSchedule
from flight_sim.timebase import Timebase
from flight_sim.vehicle import SimVehicle

__all__ = ["MESSAGE_HANDLERS", "MessageHandler", "VehicleMavlink"]

log = logging.getLogger(__name__)

MessageHandler = Callable[["VehicleMavlink", object, MavlinkLink, tuple[int, int]], None]


class VehicleMavlink:
    """MAVLink protocol logic of the simulated autopilot and gimbal, over one or more links."""

    def __init__(self, vehicle: SimVehicle, links: list[MavlinkLink], timebase: Timebase) -> None:
        self.vehicle = vehicle
        self.links = links
        self.tb = timebase
        self.ap = vehicle.autopilot
        self.gimbal = vehicle.gimbal
        self.profile = self.ap.profile
        self._last_statustext_ns: dict[str, int] = {}
        self.rejected_setpoints = 0
        self.streams = StreamSchedule(timebase, len(links))
        self.follow = FollowTargetInput()
        self.params = ParamTable(self.ap, self.follow)
        self.gimbal_manager = GimbalManager(needs_control=self.profile.gimbal_needs_primary_control)

    # ------------------------------------------------------------------ helpers
    @property
    def state(self) -> VehicleState:
        return self.vehicle.state

    def mav(self):
        """The encoder of the first link (any link's would do: encoding sends nothing)."""
        return self.links[0].conn.mav

    def send(self, link: MavlinkLink, msg, compid: int = COMPONENT_AUTOPILOT) -> None:
        link.send(msg, compid)

    def ack(self, req: CommandRequest, result: int) -> None:
        msg = self.mav().command_ack_encode(req.command, result, 0, 0, req.src[0], req.src[1])
        self.send(req.link, msg, req.compid)

    @staticmethod
    def for_us(target_system: int, target_component: int, comps=(0, COMPONENT_AUTOPILOT)) -> bool:
        return target_system in (0, SYSTEM_ID) and target_component in comps

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_WARNING, key: str | None = None) -> None:
        """STATUSTEXT on every link, at most once per simulated second per ``key``."""
        now = self.state.t_ns
        k = key or text
        last = self._last_statustext_ns.get(k)
        if last is not None and now - last < 1_000_000_000:
            return
        self._last_statustext_ns[k] = now
        log.log(
            logging.WARNING if severity <= M.MAV_SEVERITY_WARNING else logging.INFO, "STATUSTEXT: %s", text
        )
        msg = self.mav().statustext_encode(severity, text[:50].encode(), 0, 0)
        for link in self.links:
            link.send(msg)

    # ------------------------------------------------------------------ telemetry
    def emit_due(self, step: int) -> None:
        """Send every stream message due at physics step ``step`` (on every link)."""
        t_us = self.tb.t_ns(step) // 1000
        for link in self.links:
            link.set_time_us(t_us)
            for st in self.streams.due(link.index, step):
                msg = encode(self, st.msg_id)
                if msg is not None:
                    self.send(link, msg, st.compid)
        for ev in self.ap.events:
            self.statustext(ev, M.MAV_SEVERITY_INFO)
        self.ap.events.clear()

    # ------------------------------------------------------------------ incoming
    def handle(self, msg, link: MavlinkLink) -> None:
        """Apply one received message now (at the vehicle's current simulated time)."""
        mtype = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src[0] == SYSTEM_ID and src[1] in OWN_COMPONENTS:
            return  # our own echo
        handler = MESSAGE_HANDLERS.get(mtype)
        if handler is None:
            return
        try:
            handler(self, msg, link, src)
        except (ValueError, TypeError, struct.error) as exc:
            log.debug("malformed %s from %s/%s: %s", mtype, *src, exc)
            self.statustext(f"{mtype} rejected: {exc}", key=f"bad-{mtype}")


def _on_ping(vm: VehicleMavlink, msg, link, src) -> None:
    if msg.target_system == 0 and msg.target_component == 0:
        vm.send(link, vm.mav().ping_encode(msg.time_usec, msg.seq, src[0], src[1]))


def _on_timesync(vm: VehicleMavlink, msg, link, src) -> None:
    if msg.tc1 == 0:
        vm.send(link, vm.mav().timesync_encode(vm.state.t_ns, msg.ts1))


MESSAGE_HANDLERS: dict[str, MessageHandler] = {
    "PING": _on_ping,
    "TIMESYNC": _on_timesync,
    "PARAM_REQUEST_LIST": params.on_param_request_list,
    "PARAM_REQUEST_READ": params.on_param_request_read,
    "PARAM_SET": params.on_param_set,
    "SET_POSITION_TARGET_LOCAL_NED": setpoints.on_set_position_target_local_ned,
    "MISSION_REQUEST_LIST": mission.on_mission_request_list,
    "MISSION_CLEAR_ALL": mission.on_mission_clear_all,
    "MISSION_COUNT": mission.on_mission_count,
    "FOLLOW_TARGET": follow.on_follow_target,
    "GIMBAL_MANAGER_SET_PITCHYAW": gimbal_manager.on_gimbal_manager_set_pitchyaw,
    "GIMBAL_MANAGER_SET_ATTITUDE": gimbal_manager.on_gimbal_manager_set_attitude,
    "COMMAND_LONG": commands.on_command_long,
    "COMMAND_INT": commands.on_command_int,
}
