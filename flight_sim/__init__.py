"""A JSBSim multirotor with a simulated autopilot, a gimbal camera and ground truth, over MAVLink."""

__version__ = "0.1.0"
