"""Shared value types: boxes, tracker outputs, timestamped track results and predictions.

All fields carry their unit in the name (``_px``, ``_s``). Every type is a frozen dataclass, so a
message handed from one stage to the next cannot be changed behind the receiver's back.

Box forms
---------
* ``xywh``: top-left corner plus size, ``[x_px, y_px, w_px, h_px]`` (the pysot / UAV123 layout);
* ``center``: ``[cx_px, cy_px, w_px, h_px]`` with ``cx = x + w / 2``;
* ``corners``: ``[x1_px, y1_px, x2_px, y2_px]`` with ``x2 = x + w`` (continuous coordinates).

The conversions only add and subtract halves, so for coordinates that are float32 values inside
±2**20 px (every annotation format and tracker output in practice) they round-trip exactly in
float64. The benchmark's pixel-centre convention (``x + (w - 1) / 2``, as the e-LAE toolkit uses)
belongs to the metrics, not to the box.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pvtpp.compat import SLOTS, StrEnum
from pvtpp.fieldchecks import at_least, finite

__all__ = ["Box", "Prediction", "PredictionSource", "TrackResult", "TrackerOutput"]


@dataclass(frozen=True, **SLOTS)
class Box:
    """An axis-aligned box in image pixels, stored as top-left corner and size."""

    x_px: float
    y_px: float
    w_px: float
    h_px: float

    def __post_init__(self) -> None:
        for name in ("x_px", "y_px", "w_px", "h_px"):
            object.__setattr__(self, name, float(getattr(self, name)))

    # ----- constructors -------------------------------------------------------------------------
    @classmethod
    def from_xywh(cls, xywh: Sequence[float]) -> Box:
        x, y, w, h = _four("xywh", xywh)
        return cls(x, y, w, h)

    @classmethod
    def from_center(cls, cxcywh: Sequence[float]) -> Box:
        cx, cy, w, h = _four("center", cxcywh)
        return cls(cx - w / 2.0, cy - h / 2.0, w, h)

    @classmethod
    def from_corners(cls, x1y1x2y2: Sequence[float]) -> Box:
        x1, y1, x2, y2 = _four("corners", x1y1x2y2)
        return cls(x1, y1, x2 - x1, y2 - y1)

    # ----- views ----------------------------------------------------------------------------------
    @property
    def cx_px(self) -> float:
        return self.x_px + self.w_px / 2.0

    @property
    def cy_px(self) -> float:
        return self.y_px + self.h_px / 2.0

    @property
    def area_px2(self) -> float:
        return self.w_px * self.h_px

    def to_xywh(self) -> tuple[float, float, float, float]:
        return (self.x_px, self.y_px, self.w_px, self.h_px)

    def to_center(self) -> tuple[float, float, float, float]:
        return (self.cx_px, self.cy_px, self.w_px, self.h_px)

    def to_corners(self) -> tuple[float, float, float, float]:
        return (self.x_px, self.y_px, self.x_px + self.w_px, self.y_px + self.h_px)

    # ----- checks and geometry --------------------------------------------------------------------
    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in self.to_xywh())

    def is_valid(self) -> bool:
        """Finite with strictly positive size."""
        return self.is_finite() and self.w_px > 0.0 and self.h_px > 0.0

    def validated(self, where: str = "box") -> Box:
        """Return self, or raise ``ValueError`` naming ``where`` if not finite or not positive."""
        if not self.is_valid():
            raise ValueError(f"{where}: invalid box {self.to_xywh()} (needs finite values and w, h > 0)")
        return self

    def iou(self, other: Box) -> float:
        ix1 = max(self.x_px, other.x_px)
        iy1 = max(self.y_px, other.y_px)
        ix2 = min(self.x_px + self.w_px, other.x_px + other.w_px)
        iy2 = min(self.y_px + self.h_px, other.y_px + other.h_px)
        inter = max(0.0, ix2 - ix1) * max(0.0, iy2 - iy1)
        union = self.area_px2 + other.area_px2 - inter
        return inter / union if union > 0.0 else 0.0

    def clipped(self, width_px: float, height_px: float) -> Box:
        """The part of the box inside an image of the given size (may have zero size)."""
        x1 = min(max(self.x_px, 0.0), width_px)
        y1 = min(max(self.y_px, 0.0), height_px)
        x2 = min(max(self.x_px + self.w_px, 0.0), width_px)
        y2 = min(max(self.y_px + self.h_px, 0.0), height_px)
        return Box(x1, y1, x2 - x1, y2 - y1)

    def center_distance_px(self, other: Box) -> float:
        return math.hypot(self.cx_px - other.cx_px, self.cy_px - other.cy_px)


def _four(form: str, values: Sequence[float]) -> tuple[float, float, float, float]:
    vals = tuple(float(v) for v in values)
    if len(vals) != 4:
        raise ValueError(f"a {form} box needs 4 values, got {len(vals)}: {values!r}")
    return vals  # type: ignore[return-value]


@dataclass(frozen=True, **SLOTS)
class TrackerOutput:
    """What a tracker's ``track(frame)`` returns: its box and confidence for that frame.

    Trackers never read a clock; the pipeline that runs them stamps the result into a
    :class:`TrackResult` with the frame index and the world times. ``unclipped_box``: the box
    before the tracker clipped it to the image (and to its minimum size), where it clips (SiamRPN);
    the official PVT++ predictors take their motions from it.
    """

    box: Box
    score: float
    unclipped_box: Box | None = None


@dataclass(frozen=True, **SLOTS)
class TrackResult:
    """One processed frame: which frame, what box, and when processing started and finished.

    ``t_start_s`` and ``t_done_s`` are world-time seconds (frame ``f`` is shown at ``f / fps``).
    ``unclipped_box``: the tracker's :attr:`TrackerOutput.unclipped_box` (None where it has none).
    """

    frame_index: int
    box: Box
    score: float
    t_start_s: float
    t_done_s: float
    unclipped_box: Box | None = None

    def __post_init__(self) -> None:
        at_least("frame_index", self.frame_index, 0)
        finite("t_start_s", self.t_start_s)
        finite("t_done_s", self.t_done_s)
        if self.t_done_s < self.t_start_s:
            raise ValueError(f"t_done_s ({self.t_done_s}) is before t_start_s ({self.t_start_s})")

    @property
    def latency_s(self) -> float:
        return self.t_done_s - self.t_start_s


class PredictionSource(StrEnum):
    """Where a box for a frame came from."""

    TRACKER = "tracker"  # the latest raw tracker output, unchanged
    PREDICTOR = "predictor"  # a forecast by a predictor
    INIT = "init"  # the initial (ground-truth) box


@dataclass(frozen=True, **SLOTS)
class Prediction:
    """A forecast box for a target frame index (and its world time), made at ``t_made_s``.

    ``based_on_frame`` is the latest processed frame the forecast extrapolates from.
    """

    target_frame: float
    box: Box
    source: PredictionSource
    based_on_frame: int
    t_made_s: float = math.nan

    @property
    def offset_frames(self) -> float:
        return self.target_frame - self.based_on_frame
