"""Mission-protocol stubs: an empty vehicle (GCSs download the plan at connect); uploads are refused."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as M

if TYPE_CHECKING:
    from flight_sim.mavlink.server import VehicleMavlink

__all__ = ["on_mission_clear_all", "on_mission_count", "on_mission_request_list"]

# --- message handlers (see flight_sim.mavlink.server.MESSAGE_HANDLERS)


def on_mission_request_list(vm: VehicleMavlink, msg, link, src) -> None:
    if vm.for_us(msg.target_system, msg.target_component):
        vm.send(link, vm.mav().mission_count_encode(src[0], src[1], 0, msg.mission_type))


def on_mission_clear_all(vm: VehicleMavlink, msg, link, src) -> None:
    if vm.for_us(msg.target_system, msg.target_component):
        vm.send(link, vm.mav().mission_ack_encode(src[0], src[1], M.MAV_MISSION_ACCEPTED, msg.mission_type))


def on_mission_count(vm: VehicleMavlink, msg, link, src) -> None:
    if vm.for_us(msg.target_system, msg.target_component):
        result = M.MAV_MISSION_ACCEPTED if msg.count == 0 else M.MAV_MISSION_UNSUPPORTED
        vm.send(link, vm.mav().mission_ack_encode(src[0], src[1], result, msg.mission_type))
        if msg.count:
            vm.statustext("missions are not supported by this simulator", key="mission-upload")
