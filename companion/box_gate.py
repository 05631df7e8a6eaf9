"""A plausibility gate on the tracker's boxes: a box that grows over the scene or jumps is refused.

Flown through a turn (docs/missions.md, "Keeping a turning target"), the tiny SiamRPN's box grows
over the turning car within half a second (4x its area) and then jumps 250 px onto the background
or a look-alike with a score of 0.98; the loop follows the wrong box and the car leaves the view.
Neither the box's growth nor the jump is physical: the range to the target changes by a few per
cent a second, and the target moves across the image by a fraction of its size per result.

:class:`GatedTracker` wraps the flight's tracker. Each box it returns is compared with the boxes it
accepted before:

* **size**: the box's area against the reference area, the median of the last
  ``reference_results`` accepted boxes; outside ``[1 / max_area_ratio, max_area_ratio]`` it is
  refused;
* **jump**: the distance of its centre from the last accepted centre, in reference sizes
  (``sqrt`` of the reference area); the allowance is ``max_jump_sizes`` plus
  ``max_jump_sizes_per_s`` for every second since the last accepted box (the target moves on while
  boxes are refused).

A refused box is returned with score -1, below any ``tracking.min_score`` (the pipeline's
``low_score``: not fed to the predictor,
the supervisor coasts and, after ``safety.coast_s`` of refusals, holds), and the tracker is put
back on the last accepted box, centre and size (:meth:`SiamRPNTracker.set_search_box`), so its next
search is at the target's scale around where it was last seen (the predictor's search hint, where
there is one, still moves the centre). The refusals are counted and logged.
"""

from __future__ import annotations

import collections
import logging
import math
import statistics
from dataclasses import dataclass

import numpy as np

from pvtpp.fieldchecks import require_positive
from pvtpp.trackers.base import Tracker, TrackerFeatures
from pvtpp.types import Box, TrackerOutput

log = logging.getLogger(__name__)

__all__ = ["REFUSED_SCORE", "BoxGate", "BoxGateConfig", "GatedTracker", "with_box_gate"]

#: the score a refused box is returned with (below every min_score, which is in [0, 1])
REFUSED_SCORE = -1.0


@dataclass
class BoxGateConfig:
    """``tracking.box_gate`` (see the module docstring)."""

    enabled: bool = False
    max_area_ratio: float = 3.0  # refused beyond this factor of the reference area (either way)
    max_jump_sizes: float = 1.0  # centre jump allowed at once, in reference sizes
    max_jump_sizes_per_s: float = 10.0  # more allowed per second since the last accepted box
    reference_results: int = 10  # accepted boxes the reference area is the median of

    def __post_init__(self) -> None:
        require_positive(
            self,
            "max_jump_sizes",
            "max_jump_sizes_per_s",
            "reference_results",
            where="tracking.box_gate",
        )
        if not self.max_area_ratio > 1.0:
            raise ValueError(f"tracking.box_gate.max_area_ratio must be above 1, got {self.max_area_ratio:g}")


class BoxGate:
    """The decision alone: :meth:`check` a box seen at ``t_s`` against the accepted ones."""

    def __init__(self, config: BoxGateConfig) -> None:
        self.config = config
        self.reset(None, 0.0)

    def reset(self, box: Box | None, t_s: float) -> None:
        """A new track starts on ``box`` (its init box) at ``t_s``."""
        self._areas: collections.deque[float] = collections.deque(maxlen=self.config.reference_results)
        self.last: Box | None = None
        self.t_last_s = t_s
        if box is not None:
            self._accept(box, t_s)

    def _accept(self, box: Box, t_s: float) -> None:
        self._areas.append(box.area_px2)
        self.last, self.t_last_s = box, t_s

    @property
    def reference_area_px2(self) -> float:
        return statistics.median(self._areas) if self._areas else math.nan

    def check(self, box: Box, t_s: float) -> str | None:
        """None when ``box`` is accepted (and remembered), else why it is refused."""
        c = self.config
        if self.last is None:
            self._accept(box, t_s)
            return None
        ref = self.reference_area_px2
        ratio = box.area_px2 / ref if ref > 0 else math.inf
        if not (1.0 / c.max_area_ratio <= ratio <= c.max_area_ratio):
            return f"area {ratio:.2f}x the reference"
        size = math.sqrt(ref)
        jump = math.hypot(box.cx_px - self.last.cx_px, box.cy_px - self.last.cy_px) / size
        allowed = c.max_jump_sizes + c.max_jump_sizes_per_s * max(t_s - self.t_last_s, 0.0)
        if jump > allowed:
            return f"jump of {jump:.1f} sizes (allowed {allowed:.1f})"
        self._accept(box, t_s)
        return None

    def restore_box(self) -> Box | None:
        """The last accepted centre at the reference size (its aspect kept)."""
        if self.last is None:
            return None
        k = math.sqrt(self.reference_area_px2 / self.last.area_px2) if self.last.area_px2 > 0 else 1.0
        w, h = self.last.w_px * k, self.last.h_px * k
        return Box(self.last.cx_px - w / 2, self.last.cy_px - h / 2, w, h)


class GatedTracker(Tracker):
    """``inner`` behind a :class:`BoxGate` (see the module docstring). Boxes are judged in image
    pixels; the time of a box is its frame index over ``fps`` (set by the pipeline through
    :meth:`set_frame_index`, which this wrapper asks for)."""

    needs_frame_index = True

    def __init__(self, inner: Tracker, config: BoxGateConfig, fps: float) -> None:
        self.inner = inner
        self.gate = BoxGate(config)
        self.fps = float(fps)
        self.name = inner.name
        self.provides_features = inner.provides_features
        self.deterministic = inner.deterministic
        self.accepts_search_centre = inner.accepts_search_centre
        self.needs_ground_truth = inner.needs_ground_truth
        self._frame_index = 0
        self.refusals = 0

    def set_frame_index(self, frame_index: int) -> None:
        self._frame_index = int(frame_index)
        if self.inner.needs_frame_index:
            self.inner.set_frame_index(frame_index)

    def set_search_centre(self, cx_px: float, cy_px: float) -> None:
        self.inner.set_search_centre(cx_px, cy_px)

    def features(self) -> TrackerFeatures | None:
        return self.inner.features()

    def init(self, frame: np.ndarray, box: Box) -> None:
        self.inner.init(frame, box)
        self.gate.reset(box, self._frame_index / self.fps)

    def track(self, frame: np.ndarray) -> TrackerOutput:
        out = self.inner.track(frame)
        if not (out.box.is_finite() and out.box.is_valid() and math.isfinite(out.score)):
            return out  # the pipeline refuses it on its own
        why = self.gate.check(out.box, self._frame_index / self.fps)
        if why is None:
            return out
        self.refusals += 1
        log.info("box gate: frame %d's box %s refused (%s)", self._frame_index, out.box.to_xywh(), why)
        back = self.gate.restore_box()
        set_box = getattr(self.inner, "set_search_box", None)
        if back is not None and set_box is not None:
            set_box(back)
        elif back is not None and self.inner.accepts_search_centre:
            self.inner.set_search_centre(back.cx_px, back.cy_px)
        return TrackerOutput(out.box, REFUSED_SCORE, out.unclipped_box)


def with_box_gate(tracker: Tracker, config: BoxGateConfig, fps: float) -> Tracker:
    """The flight's tracker: behind the gate when it is enabled, as it is otherwise."""
    return GatedTracker(tracker, config, fps) if config.enabled else tracker
