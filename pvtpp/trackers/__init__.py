"""Visual trackers: the contract is in :mod:`pvtpp.trackers.base`; build one with :func:`load_tracker`.

Registered ids (``pvtpp list trackers``): ``siamrpn-mobilev2-v1``, ``siamrpn-r50-v1`` (pysot
checkpoints), ``siamrpn-tiny-v1`` / ``default`` (the project-trained default), ``siamrpn-tiny-v2`` (v1 fine-tuned
on the simulator's renders; the bare ``siamrpn-tiny`` is v2), ``siammask-r50-v1`` (pysot's
``siammask_r50_l3``; needs its checkpoint), ``siamrpn-tiny-lt-v1``
(the same network with long-term re-detection and distractor awareness), ``opencv-mil-v1``
and, with the contrib wheel, ``opencv-kcf-v1``, ``opencv-csrt-v1``, ``opencv-mosse-v1``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pvtpp.trackers.base import Tracker, TrackerFeatures

__all__ = ["Tracker", "TrackerFeatures", "load_tracker", "shipped_weights", "tracker_class"]


def load_tracker(name: str, checkpoint: str | Path | None = None, **kw: Any) -> Tracker:
    """Build the registered tracker ``name`` (a bare name picks its newest version).

    ``checkpoint`` is a weights file for learned trackers (pysot / PVT++ ``.pth`` for the
    ``siamrpn-mobilev2`` / ``siamrpn-r50`` ids; a project checkpoint for ``siamrpn-tiny``). Other
    keywords go to the tracker's factory (``gt-noise`` takes ``ground_truth=``).
    """
    from pvtpp.registries import TRACKERS

    factory = TRACKERS.load(name)
    if checkpoint is not None:
        kw["checkpoint"] = checkpoint
    tracker = factory(**kw)
    if not isinstance(tracker, Tracker):
        raise TypeError(f"tracker {name!r} built a {type(tracker).__name__}, not a Tracker")
    return tracker


def tracker_class(name: str) -> type[Tracker] | None:
    """The class the registered tracker ``name`` resolves to, None for one registered as a factory
    function (its capabilities, ``needs_ground_truth`` and ``provides_features``, are known once
    built). The one place that tells a registered class from a factory."""
    from pvtpp.registries import TRACKERS

    target = TRACKERS.load(name)
    return target if isinstance(target, type) and issubclass(target, Tracker) else None


def shipped_weights(name: str) -> Path | None:
    """The weights the registered tracker ``name`` (an id, alias or bare name) loads when no
    checkpoint is given: a file, or a folder for an export (``siamrpn-tiny-onnx-v1``); None for
    trackers without shipped weights and unknown names. Declared with each registration in
    :mod:`pvtpp.registries`."""
    from pvtpp.registries import TRACKERS

    if name not in TRACKERS:
        return None
    return TRACKERS.resolve(name).shipped_weights()
