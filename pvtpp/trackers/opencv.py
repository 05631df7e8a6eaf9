"""OpenCV trackers behind the project's :class:`~pvtpp.trackers.base.Tracker` contract.

``TrackerMIL`` ships in the base ``opencv-python-headless`` wheel; KCF, CSRT and MOSSE need
``opencv-contrib-python-headless`` instead (the two wheels conflict: install one or the other).
Which are present is detected at run time (:func:`available_kinds`).

OpenCV's MIL draws its training samples from a random generator inside OpenCV that
``cv2.setRNGSeed`` does not reach, so MIL is not bit-for-bit reproducible (``deterministic`` is
False on MIL instances); KCF, CSRT and MOSSE are deterministic.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from pvtpp.trackers.base import Tracker, check_bgr_frame
from pvtpp.types import Box, TrackerOutput

__all__ = ["OpenCVTracker", "TrackerUnavailableError", "available_kinds"]

#: kind -> candidate factory paths inside cv2 (first present wins)
_FACTORIES: dict[str, tuple[str, ...]] = {
    "mil": ("TrackerMIL_create", "TrackerMIL.create", "legacy.TrackerMIL_create"),
    "kcf": ("TrackerKCF_create", "TrackerKCF.create", "legacy.TrackerKCF_create"),
    "csrt": ("TrackerCSRT_create", "TrackerCSRT.create", "legacy.TrackerCSRT_create"),
    "mosse": ("legacy.TrackerMOSSE_create", "TrackerMOSSE_create", "legacy.TrackerMOSSE.create"),
}


class TrackerUnavailableError(RuntimeError):
    """The installed OpenCV build lacks this tracker (contrib trackers need the contrib wheel)."""


def _resolve(kind: str) -> Any | None:
    import cv2

    for path in _FACTORIES[kind]:
        obj: Any = cv2
        for part in path.split("."):
            obj = getattr(obj, part, None)
            if obj is None:
                break
        if obj is not None:
            return obj
    return None


def available_kinds() -> list[str]:
    """The OpenCV tracker kinds the installed cv2 provides."""
    return [k for k in _FACTORIES if _resolve(k) is not None]


class OpenCVTracker(Tracker):
    """One of OpenCV's trackers (``kind``: mil, kcf, csrt, mosse). Boxes are integer pixels."""

    name: ClassVar[str] = "opencv"
    provides_features: ClassVar[bool] = False

    def __init__(self, kind: str = "mil", checkpoint: object = None) -> None:
        if kind not in _FACTORIES:
            raise ValueError(f"unknown OpenCV tracker kind {kind!r} (known: {', '.join(_FACTORIES)})")
        if checkpoint is not None:
            raise ValueError(f"opencv-{kind} takes no checkpoint (got {checkpoint!r})")
        factory = _resolve(kind)
        if factory is None:
            import cv2

            raise TrackerUnavailableError(
                f"cv2 {cv2.__version__} has no {kind.upper()} tracker; install opencv-contrib-python-headless "
                "instead of opencv-python-headless (the wheels conflict). Available here: "
                + ", ".join(available_kinds())
            )
        self.kind = kind
        self.deterministic = kind != "mil"  # type: ignore[misc]
        self._factory = factory
        self._impl: Any = None
        self._last: Box | None = None

    def init(self, frame: np.ndarray, box: Box) -> None:
        check_bgr_frame(frame, f"opencv-{self.kind}.init")
        box = box.validated(f"opencv-{self.kind}.init box")
        self._impl = self._factory()
        rect = (
            round(box.x_px),
            round(box.y_px),
            max(1, round(box.w_px)),
            max(1, round(box.h_px)),
        )
        self._impl.init(frame, rect)
        self._last = box

    def track(self, frame: np.ndarray) -> TrackerOutput:
        if self._impl is None or self._last is None:
            raise RuntimeError(f"opencv-{self.kind}.track called before init")
        check_bgr_frame(frame, f"opencv-{self.kind}.track")
        ok, rect = self._impl.update(frame)
        if ok:
            x, y, w, h = (float(v) for v in rect)
            if w > 0 and h > 0 and all(np.isfinite([x, y, w, h])):
                self._last = Box(x, y, w, h)
                # OpenCV's own confidence where the tracker has one; -1 means "not provided",
                # then a successful update counts as 1 (a lost target gives 0 below)
                score = (
                    float(self._impl.getTrackingScore()) if hasattr(self._impl, "getTrackingScore") else -1.0
                )
                if score < 0:
                    score = 1.0
                return TrackerOutput(self._last, score)
        # lost: keep the last box, with score 0 (the contract needs a box every frame)
        return TrackerOutput(self._last, 0.0)


def mil(checkpoint: object = None, **kw: Any) -> OpenCVTracker:
    return OpenCVTracker("mil", checkpoint, **kw)


def kcf(checkpoint: object = None, **kw: Any) -> OpenCVTracker:
    return OpenCVTracker("kcf", checkpoint, **kw)


def csrt(checkpoint: object = None, **kw: Any) -> OpenCVTracker:
    return OpenCVTracker("csrt", checkpoint, **kw)


def mosse(checkpoint: object = None, **kw: Any) -> OpenCVTracker:
    return OpenCVTracker("mosse", checkpoint, **kw)
