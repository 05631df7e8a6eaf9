"""PVT++: latency-aware predictive visual tracking.

The top-level import is light: torch, cv2 and jsbsim are imported only when a tracker, predictor
or model that needs them is loaded.
"""

from pvtpp.clock import Clock, MonotonicClock, VirtualClock
from pvtpp.types import Box, Prediction, PredictionSource, TrackerOutput, TrackResult

__version__ = "0.1.0"


def load_tracker(name: str, checkpoint=None, **kw):
    """Build a registered tracker by id, e.g. ``load_tracker("siamrpn-mobilev2", checkpoint="model.pth")``.

    See :func:`pvtpp.trackers.load_tracker`.
    """
    from pvtpp.trackers import load_tracker as _load

    return _load(name, checkpoint=checkpoint, **kw)


def load_predictor(path_or_name, **overrides):
    """A predictor from a registry id (``kf``, ``pvtpp-m``, ...) or a checkpoint file (the project's
    own or an official PVT++ release); see :func:`pvtpp.predictors.loading.load_predictor`."""
    from pvtpp.predictors.loading import load_predictor as _load

    return _load(path_or_name, **overrides)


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
    "load_predictor",
    "load_tracker",
]
