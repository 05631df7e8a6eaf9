"""PVT++: latency-aware predictive visual tracking.

The top-level import is light: torch, cv2 and jsbsim are imported only when a tracker, predictor
or model that needs them is loaded.
"""

from pvtpp.clock import Clock, MonotonicClock, VirtualClock
from pvtpp.types import Box, Prediction, PredictionSource, TrackerOutput, TrackResult

__version__ = "0.1.0"

__all__ = [
    "Box",
    "Clock",
    "MonotonicClock",
    "Prediction",
    "PredictionSource",
    "TrackResult",
    "TrackerOutput",
    "VirtualClock",
    "__version__",
]
