"""The simulated vehicle's MAVLink face: autopilot (system 1, component 1) and gimbal device (154).

:class:`MavlinkLink` (:mod:`.link`) is one endpoint (any pymavlink URL). :class:`VehicleMavlink`
(:mod:`.server`) is the protocol logic; it dispatches by table and keeps each concern in its module:

* :mod:`.encoders`: message id -> encoder (telemetry and requested messages);
* :mod:`.commands`: command id -> handler (COMMAND_LONG / COMMAND_INT, one COMMAND_ACK each);
* :mod:`.server`: message type -> handler for everything received;
* :mod:`.streams` (message intervals), :mod:`.params` (the parameter protocol),
  :mod:`.setpoints`, :mod:`.follow` (FOLLOW_TARGET), :mod:`.gimbal_manager` (Gimbal Protocol v2),
  :mod:`.mission` (mission-protocol stubs).

Adding a MAVLink message means one entry in a table; what differs between PX4 and ArduPilot is the
:class:`flight_sim.profiles.AutopilotProfile`'s.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from flight_sim.mavlink.link import MavlinkLink, ReceivedMessage
from flight_sim.mavlink.server import VehicleMavlink

__all__ = ["MavlinkLink", "ReceivedMessage", "VehicleMavlink"]
