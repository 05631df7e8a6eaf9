"""MAVLink identities of this system's parts, in one place for the companion, the simulator and the GCS.

The numbers are the MAVLink common dialect's (``MAV_COMPONENT``, ``MAV_RESULT``); they are written
out here so that modules that must not import pymavlink at import time (the mission's process
launcher, configs) use the same values as those that do. ``flight_sim`` may import this module, as
it imports :mod:`companion.wire`: both are wire formats shared by the two sides.
"""

from __future__ import annotations

__all__ = [
    "COMPONENT_AUTOPILOT",
    "COMPONENT_CAMERA",
    "COMPONENT_GIMBAL",
    "COMPONENT_ONBOARD_COMPUTER",
    "MAV_RESULT_ACCEPTED",
    "MAV_RESULT_DENIED",
    "MAV_RESULT_FAILED",
    "MAV_RESULT_TEMPORARILY_REJECTED",
    "MAV_RESULT_UNSUPPORTED",
]

#: MAV_COMP_ID_AUTOPILOT1: the (simulated) flight controller
COMPONENT_AUTOPILOT = 1
#: MAV_COMP_ID_CAMERA: the companion's MAVLink camera component (Camera Protocol v2 tracking)
COMPONENT_CAMERA = 100
#: MAV_COMP_ID_GIMBAL: the gimbal device (its manager runs in the autopilot, as in PX4)
COMPONENT_GIMBAL = 154
#: MAV_COMP_ID_ONBOARD_COMPUTER: the companion's vehicle link (setpoints, gimbal, follow target)
COMPONENT_ONBOARD_COMPUTER = 191

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
