"""Where a Siamese tracker looks and which peak it takes: long-term re-detection, distractors, scores.

:class:`SearchConfig` holds three optional behaviours of :class:`pvtpp.trackers.siamrpn.SiamRPNTracker`:

* **Long-term re-detection** (pysot's ``SiamRPNLTTracker``): after a frame whose best score is below
  ``confidence_low`` the next search region is ``lost_instance_size_px`` wide instead of the normal
  instance size (pysot: 831 vs 255), with an almost flat cosine window (``lost_window_influence``,
  pysot: 0.001); a frame scoring above ``confidence_high`` returns to the normal search. While the
  score is below ``confidence_low`` the tracker does not adopt the box it found (its state stays at
  the last confident box), but reports it with its score so that the caller can judge it.
* **Distractor awareness** (DaSiamRPN's idea, with positions instead of appearance because a
  look-alike car scores like the target): the strong peaks of the score map other than the chosen
  one are remembered as distractors (:class:`DistractorMemory`, positions and velocities in image
  pixels); in later frames a peak that lies where a remembered distractor is predicted to be, and
  further from the search centre (the motion prior: the last box or the caller's forecast) than
  that distractor's prediction, is down-weighted by ``distractor_penalty``.
* **Template update** (``template_update``, a :class:`TemplateUpdate`): after ``frames`` consecutive
  confident frames the exemplar's features are blended with those of a crop at the tracked box, so
  that a car that turns (seen from behind, then from the side) keeps scoring; pysot keeps the init
  frame's exemplar (rate 0, the default).
* **Relative score** (``relative_score``): scores are reported as a fraction of the target's own
  score on its init frame (capped at 1). The tiny network scores a car 0.95-1.0 but a person
  0.02-0.06 while it localises both (IoU 0.7-0.97 offline). Flown on follow-person-v1 it starts
  the track but does not hold it (background reads above the companion's ``min_score`` too:
  mean CLE 145 px, docs/missions.md), so no mission uses it.

Everything here is numpy on the score map; the network call stays in the tracker.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pvtpp.fieldchecks import require_in_range, require_integer, require_positive

__all__ = [
    "ADAPTIVE_UPDATE",
    "DistractorMemory",
    "Peak",
    "SearchConfig",
    "TemplateUpdate",
    "distractor_weights",
    "find_peaks",
]


@dataclass(frozen=True)
class TemplateUpdate:
    """The exemplar becomes ``(1 - rate) * exemplar + rate * new`` (every level of its neck features,
    the new one cropped at the tracked box) after ``frames`` consecutive frames scoring at least
    ``min_score``; rate 0: never."""

    rate: float = 0.0
    frames: int = 5
    min_score: float = 0.95

    def __post_init__(self) -> None:
        where = "siamrpn template_update"
        require_in_range(self, "rate", 0.0, 1.0, where=where)
        require_integer(self, "frames", minimum=1, where=where)
        require_in_range(self, "min_score", 0.0, 1.0, where=where)


#: the default tracker's update (siamrpn-tiny-adaptive-v1): a tenth of a new exemplar after five
#: frames scoring 0.95 or more (the tiny network scores a tracked car 0.95-1.0; ten frames, the
#: first setting flown, lost more flights at 71 / 166 ms: docs/missions.md, "Template update")
ADAPTIVE_UPDATE = TemplateUpdate(rate=0.1)


@dataclass(frozen=True)
class SearchConfig:
    """The long-term and distractor options of a SiamRPN tracker (both off: pysot's plain tracker)."""

    long_term: bool = False
    lost_instance_size_px: int = 831
    confidence_low: float = 0.85
    confidence_high: float = 0.95
    lost_window_influence: float = 0.001
    distractor_aware: bool = False
    #: a peak scoring at least this fraction of the best one is a candidate (and a distractor if not taken)
    distractor_ratio: float = 0.3
    #: score multiplier of a candidate that sits on a remembered distractor's predicted position
    distractor_penalty: float = 0.2
    #: a peak within this many target diagonals of a distractor's prediction is that distractor
    distractor_gate: float = 0.75
    #: frames a distractor is remembered without being seen again
    distractor_frames: int = 15
    #: at most this many peaks are compared each frame
    max_peaks: int = 5
    #: report scores relative to the target's score on its init frame
    relative_score: bool = False
    #: the exemplar's update (off: the init frame's exemplar for the whole track, as pysot)
    template_update: TemplateUpdate = TemplateUpdate()

    def __post_init__(self) -> None:
        where = "siamrpn search"
        require_integer(self, "lost_instance_size_px", where=where)
        require_in_range(self, "lost_instance_size_px", 255, 2047, where=where)
        require_in_range(self, "confidence_low", 0.0, 1.0, where=where)
        require_in_range(self, "confidence_high", 0.0, 1.0, where=where)
        if self.confidence_high < self.confidence_low:
            raise ValueError(
                f"{where}: confidence_high ({self.confidence_high}) must be >= confidence_low ({self.confidence_low})"
            )
        require_in_range(self, "lost_window_influence", 0.0, 1.0, where=where)
        require_in_range(self, "distractor_ratio", 0.0, 1.0, where=where)
        require_in_range(self, "distractor_penalty", 0.0, 1.0, where=where)
        require_positive(self, "distractor_gate", where=where)
        require_integer(self, "distractor_frames", "max_peaks", minimum=1, where=where)


@dataclass(frozen=True)
class Peak:
    """A local maximum of the score map: its anchor index, its value and its centre in image pixels."""

    index: int
    value: float
    x_px: float
    y_px: float


def find_peaks(
    pscore: np.ndarray,
    centres_px: np.ndarray,
    anchor_num: int,
    score_size: int,
    radius_cells: float,
    ratio: float,
    max_peaks: int,
) -> list[Peak]:
    """The strongest peaks of ``pscore`` (``anchor_num * score_size**2`` values, pysot's order:
    anchor-major), best first: each at least ``ratio`` times the best, at least ``radius_cells``
    score-map cells from every stronger one. ``centres_px``: 2 x N box centres in image pixels."""
    per_anchor = pscore.reshape(anchor_num, score_size * score_size)
    best_anchor = np.argmax(per_anchor, axis=0)
    cell_value = per_anchor[best_anchor, np.arange(score_size * score_size)]
    order = np.argsort(-cell_value, kind="stable")
    top = float(cell_value[order[0]])
    peaks: list[Peak] = []
    taken: list[tuple[int, int]] = []
    r2 = float(radius_cells) ** 2
    for cell in order:
        v = float(cell_value[cell])
        if not math.isfinite(v) or v < ratio * top or len(peaks) >= max_peaks:
            break
        row, col = divmod(int(cell), score_size)
        if any((row - r) ** 2 + (col - c) ** 2 < r2 for r, c in taken):
            continue
        taken.append((row, col))
        idx = int(best_anchor[cell]) * score_size * score_size + int(cell)
        peaks.append(Peak(idx, v, float(centres_px[0, idx]), float(centres_px[1, idx])))
    return peaks


@dataclass
class _Distractor:
    x_px: float
    y_px: float
    vx_px: float = 0.0
    vy_px: float = 0.0
    unseen: int = 0

    def predicted(self) -> tuple[float, float]:
        n = self.unseen + 1
        return self.x_px + n * self.vx_px, self.y_px + n * self.vy_px


@dataclass
class DistractorMemory:
    """Look-alikes seen near the target (image pixels, per tracked frame), with their velocities."""

    gate_px: float = 30.0
    max_unseen: int = 15
    items: list[_Distractor] = field(default_factory=list)

    def clear(self) -> None:
        self.items.clear()

    def predictions(self) -> list[tuple[float, float]]:
        return [d.predicted() for d in self.items]

    def update(self, seen_px: list[tuple[float, float]]) -> None:
        """This frame's distractor peaks: each matched to the nearest prediction within the gate
        (updating its position and velocity) or remembered as a new one; the unmatched age out."""
        free = list(range(len(self.items)))
        fresh: list[_Distractor] = []
        for x, y in seen_px:
            best, best_d = None, self.gate_px
            for k in free:
                px, py = self.items[k].predicted()
                d = math.hypot(x - px, y - py)
                if d < best_d:
                    best, best_d = k, d
            if best is None:
                fresh.append(_Distractor(x, y))
                continue
            free.remove(best)
            it = self.items[best]
            n = it.unseen + 1
            vx, vy = (x - it.x_px) / n, (y - it.y_px) / n
            it.vx_px, it.vy_px = 0.5 * it.vx_px + 0.5 * vx, 0.5 * it.vy_px + 0.5 * vy
            it.x_px, it.y_px, it.unseen = x, y, 0
        for k in free:
            self.items[k].unseen += 1
        self.items = [d for d in self.items if d.unseen <= self.max_unseen] + fresh


def distractor_weights(
    peaks: list[Peak],
    prior_px: tuple[float, float],
    distractors: list[tuple[float, float]],
    gate_px: float,
    penalty: float,
) -> np.ndarray:
    """One multiplier per peak: ``penalty`` for a peak within ``gate_px`` of a distractor's predicted
    position and nearer to it than to the motion prior ``prior_px``, 1 otherwise."""
    w = np.ones(len(peaks))
    for i, p in enumerate(peaks):
        d_prior = math.hypot(p.x_px - prior_px[0], p.y_px - prior_px[1])
        for dx, dy in distractors:
            d = math.hypot(p.x_px - dx, p.y_px - dy)
            if d < gate_px and d < d_prior:
                w[i] = penalty
                break
    return w
