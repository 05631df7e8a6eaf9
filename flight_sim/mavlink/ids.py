"""The simulated vehicle's own MAVLink identities (the system's shared ones are :mod:`companion.mavlink_ids`)."""

from __future__ import annotations

from companion.mavlink_ids import COMPONENT_AUTOPILOT, COMPONENT_GIMBAL

__all__ = ["COMPONENT_GIMBAL", "OWN_COMPONENTS", "SYSTEM_ID"]

#: the simulated vehicle's system id
SYSTEM_ID = 1
#: the components that speak for the simulated vehicle (messages from them are our own echo)
OWN_COMPONENTS = (COMPONENT_AUTOPILOT, COMPONENT_GIMBAL)
