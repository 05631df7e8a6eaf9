"""The onboard tracking companion: frames -> tracker -> PVT++ predictor -> MAVLink setpoints."""

__version__ = "0.1.0"
