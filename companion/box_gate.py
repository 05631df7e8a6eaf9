"""A plausibility gate on the tracker's boxes: a box may not balloon over the scene or jump.

Flown through a turn (docs/missions.md, "Keeping a turning target"), the tiny SiamRPN's box grows
over the turning car (x8 its area in 0.8 s, 13x a second, while the car's own box changes by
1.2x) and then jumps 150-250 px onto the background or a look-alike with a score of 0.9; the loop
follows the wrong box and the car leaves the view. A real target's box changes its area far more
slowly while it is tracked (x1.4 over 1.1 s through turn90's corner; faster only in short spells,
over 0.3 s windows of the manoeuvre flights' ground truth up to 2-9x a second as the gimbal pitches
or the car leaves the view) and moves by a fraction of its size per result.

:class:`GatedTracker` wraps the flight's tracker. Each box it returns is compared with the last
box it accepted (at ``t_last``):

* **jump**: the distance of its centre from the last accepted centre, in sizes of that box
  (``sqrt(w h)``); the allowance is ``max_jump_sizes`` plus ``max_jump_sizes_per_s`` for every
  second since the last accepted box (the target moves on while boxes are refused). Beyond it the
  box is **refused**: returned with score -1, below any ``tracking.min_score`` (the pipeline's
  ``low_score``: not fed to the predictor, the supervisor coasts and, after ``safety.coast_s`` of
  refusals, holds), and the tracker is put back on the last accepted box, centre and size
  (:meth:`SiamRPNTracker.set_search_box`; the predictor's search hint, where there is one, still
  moves the centre).
* **size**: its area may differ from the last accepted one by at most a factor
  ``max_area_rate_per_s`` per second since; beyond, the box is **clamped** to that area (its
  centre and aspect kept), returned so, and the tracker's own size is set to it, so that its next
  search is at a scale the target can have.

Refusals are counted (``refusals``) and logged (INFO), clamps counted (``clamps``); neither is a
flight-log record yet (a refusal shows there as ``low_score`` with score -1).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from pvtpp.fieldchecks import require_positive
from pvtpp.trackers.base import Tracker, TrackerFeatures
from pvtpp.types import Box, TrackerOutput

log = logging.getLogger(__name__)

__all__ = [
    "REFUSED_SCORE",
    "BoxGate",
    "BoxGateConfig",
    "GateDecision",
    "GatedTracker",
    "jump_refusal",
    "with_box_gate",
]

#: the score a refused box is returned with (below every min_score, which is in [0, 1])
REFUSED_SCORE = -1.0


@dataclass
class BoxGateConfig:
    """``tracking.box_gate`` (see the module docstring)."""

    enabled: bool = True
    max_jump_sizes: float = 1.0  # centre jump allowed at once, in sizes of the last accepted box
    # more allowed per second since the last accepted box (10 until the canopy stop showed a peak on
    # the canopy's edge let in 0.1 s after its refusal; docs/missions.md, "The box gate")
    max_jump_sizes_per_s: float = 5.0
    max_area_rate_per_s: float = 1.5  # the area may change by at most this factor a second

    def __post_init__(self) -> None:
        require_positive(self, "max_jump_sizes", "max_jump_sizes_per_s", where="tracking.box_gate")
        if not self.max_area_rate_per_s > 1.0:
            raise ValueError(
                f"tracking.box_gate.max_area_rate_per_s must be above 1, got {self.max_area_rate_per_s:g}"
            )


@dataclass(frozen=True)
class GateDecision:
    """What the gate made of one box: ``box`` as accepted (clamped where ``clamped``), or None
    when ``refused`` (``why`` says why)."""

    box: Box | None
    clamped: bool = False
    why: str = ""


def jump_refusal(config: BoxGateConfig, last: Box, box: Box, dt_s: float) -> str:
    """Why ``box`` is too far from ``last`` (seen ``dt_s`` earlier) to be the same target: its
    centre moved more than ``max_jump_sizes + max_jump_sizes_per_s * dt_s`` sizes (``sqrt(w h)``)
    of ``last``; "" when it is not (``last`` must have a positive area)."""
    size = math.sqrt(last.area_px2)
    jump = math.hypot(box.cx_px - last.cx_px, box.cy_px - last.cy_px) / size
    allowed = config.max_jump_sizes + config.max_jump_sizes_per_s * dt_s
    return f"jump of {jump:.1f} sizes (allowed {allowed:.1f})" if jump > allowed else ""


class BoxGate:
    """The decision alone: :meth:`check` a box seen at ``t_s`` against the last accepted one."""

    def __init__(self, config: BoxGateConfig) -> None:
        self.config = config
        self.reset(None, 0.0)

    def reset(self, box: Box | None, t_s: float) -> None:
        """A new track starts on ``box`` (its init box) at ``t_s``."""
        self.last = box
        self.t_last_s = t_s

    def check(self, box: Box, t_s: float) -> GateDecision:
        c = self.config
        last = self.last
        if last is None or last.area_px2 <= 0:
            self.last, self.t_last_s = box, t_s
            return GateDecision(box)
        dt = max(t_s - self.t_last_s, 0.0)
        why = jump_refusal(c, last, box, dt)
        if why:
            return GateDecision(None, why=why)
        step = math.log(c.max_area_rate_per_s) * dt
        change = math.log(max(box.area_px2, 1e-9) / last.area_px2)
        clamped = abs(change) > step
        if clamped:
            k = math.exp((min(max(change, -step), step) - change) / 2)  # the side lengths' factor
            w, h = box.w_px * k, box.h_px * k
            box = Box(box.cx_px - w / 2, box.cy_px - h / 2, w, h)
        self.last, self.t_last_s = box, t_s
        return GateDecision(box, clamped)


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
        self.accepts_search_box = inner.accepts_search_box
        self.can_redetect = inner.can_redetect
        self.needs_ground_truth = inner.needs_ground_truth
        self._frame_index = 0
        self.refusals = 0
        self.clamps = 0

    def set_frame_index(self, frame_index: int) -> None:
        self._frame_index = int(frame_index)
        if self.inner.needs_frame_index:
            self.inner.set_frame_index(frame_index)

    def set_search_centre(self, cx_px: float, cy_px: float) -> None:
        self.inner.set_search_centre(cx_px, cy_px)

    def set_search_box(self, box: Box) -> None:
        """The owner puts the track back on ``box`` (re-acquired): the inner tracker searches
        there next, and the gate judges the next boxes against it (at the current frame's time)."""
        self.inner.set_search_box(box)
        self.gate.reset(box, self._frame_index / self.fps)

    def redetect(self, frame: np.ndarray, around: Box, widen: float) -> list[TrackerOutput]:
        """The inner tracker's candidates, ungated (the owner judges them)."""
        return self.inner.redetect(frame, around, widen)

    def features(self) -> TrackerFeatures | None:
        return self.inner.features()

    def init(self, frame: np.ndarray, box: Box) -> None:
        self.inner.init(frame, box)
        self.gate.reset(box, self._frame_index / self.fps)

    def track(self, frame: np.ndarray) -> TrackerOutput:
        out = self.inner.track(frame)
        if not (out.box.is_finite() and out.box.is_valid() and math.isfinite(out.score)):
            return out  # the pipeline refuses it on its own
        d = self.gate.check(out.box, self._frame_index / self.fps)
        if d.box is not None and not d.clamped:
            return out
        if d.box is not None:
            self.clamps += 1
            self._put_back(d.box)
            return TrackerOutput(d.box, out.score, d.box)
        self.refusals += 1
        log.info("box gate: frame %d's box %s refused (%s)", self._frame_index, out.box.to_xywh(), d.why)
        if self.gate.last is not None:
            self._put_back(self.gate.last)
        return TrackerOutput(out.box, REFUSED_SCORE, out.unclipped_box)

    def _put_back(self, box: Box) -> None:
        if self.inner.accepts_search_box:
            self.inner.set_search_box(box)
        elif self.inner.accepts_search_centre:
            self.inner.set_search_centre(box.cx_px, box.cy_px)


def with_box_gate(tracker: Tracker, config: BoxGateConfig, fps: float) -> Tracker:
    """The flight's tracker: behind the gate when it is enabled, as it is otherwise."""
    return GatedTracker(tracker, config, fps) if config.enabled else tracker
