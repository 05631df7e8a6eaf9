"""Re-acquisition after the target is lost: search wide, take the target back only on evidence.

When the supervisor goes LOST because the *target* was lost (not the video), the vehicle holds as
before (zero velocity, gimbal held, STATUSTEXT), but the tracker keeps running on new frames in
its re-detection mode (:meth:`pvtpp.trackers.base.Tracker.redetect`, declared by
``can_redetect``: for the SiamRPN trackers a wide search region growing from the normal one to
``lost_instance_size_px`` over ``widen_s``) around the last accepted box, redrawn for each frame's
camera attitude. Each processed frame's candidates are judged by :class:`Reacquirer`:

* a candidate is **eligible** when its score is at least ``min_score`` and its size
  (``sqrt(w h)``) is within a factor ``max_size_factor`` of the last accepted box's;
* of the eligible ones the **nearest** to the reference is taken: the previous frame's candidate
  while a run of candidates is being counted, otherwise the last accepted box (look-alikes are
  the danger: nearest-first keeps a run on one object);
* the taken candidate must be **consistent** with the previous one: the box gate's jump rule
  (:func:`companion.box_gate.jump_refusal`, ``tracking.box_gate``'s allowance) between the two; a
  jump starts a new run on the new candidate;
* after ``frames`` consecutive consistent candidates the target is **re-acquired**: the last one
  becomes the track's box (the template is kept), the predictor is reset (no forecast across the
  gap), the supervisor goes LOST -> ACTIVE and following resumes from rest.

A frame without an eligible candidate ends the run. After ``max_s`` without re-acquiring, the
companion gives up (stays LOST, says so) as it did before this existed.

With ``around: predicted`` the search is centred, for each frame, on the world-frame target's
predicted position drawn in that frame's camera at the size the target has there
(:attr:`Reacquirer.around_source`, given by the owner from :mod:`companion.target_state`: the size
of the boxes trusted before the loss, not of one that grew over the hidden target), and that box is
also the reference of the nearest-first choice and of the size check; where it has none (no world
estimate) the last accepted box is, as with ``around: last``.

With ``min_appearance`` above 0 a candidate must also look like the target did when the track
began (:mod:`companion.appearance`: its colour histogram's similarity with the first box's at
least ``min_appearance``): background of another colour that scores high (a building corner) is
refused, a look-alike of the same colour is not.

What the rule cannot tell apart: a look-alike (the same colour and size: the overtake and trees
missions' second car) that sits nearer the last box than the target when the search starts, or
that the target's run hands over to within one jump allowance, is taken as the target; the rule
judges position, size and score, not identity. Each decision is a flight-log ``reacquire`` record
(:func:`decision_record`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from companion.appearance import colour_histogram, similarity
from companion.box_gate import BoxGateConfig, jump_refusal
from companion.sources.base import Frame
from pvtpp.clock import Clock
from pvtpp.fieldchecks import require_in_range, require_integer, require_positive
from pvtpp.trackers.base import Tracker
from pvtpp.types import Box, TrackerOutput

log = logging.getLogger(__name__)

__all__ = [
    "REACQUIRED_REASON",
    "REACQUIRE_RECORD",
    "SEARCH_REASONS",
    "ReacquireConfig",
    "ReacquireDecision",
    "Reacquirer",
    "decision_record",
    "redetect_into",
    "resume_tracker",
]

#: the flight-log record type of one re-detection decision
REACQUIRE_RECORD = "reacquire"
#: the ``reason`` of the observation (and frame record) on which the target was re-acquired
REACQUIRED_REASON = "reacquired"
#: the ``reason`` of the other observations of a search (logged as ``reacquire`` records only)
SEARCH_REASONS = ("reacquire_refused", "reacquire_pending")


@dataclass
class ReacquireConfig:
    """``tracking.reacquire`` (see the module docstring)."""

    enabled: bool = True
    max_s: float = 10.0  # give up (stay LOST) after this long without re-acquiring
    # a candidate's tracker score must be at least this (pysot's long-term confidence_high: the
    # tiny network scores follow-car's car 0.95-1.0 and background it settled on 0.86-0.89 in a
    # flight, but the occlusion scenes' green car only 0.46-0.94: docs/missions.md, canopy stop)
    min_score: float = 0.95
    frames: int = 3  # consecutive processed frames with a consistent candidate
    max_size_factor: float = 2.0  # sqrt(w h) within this factor of the last accepted box's
    widen_s: float = 1.0  # the search grows from the normal region to the widest over this
    # where the search is centred and what candidates are measured against: "last" (the last
    # accepted box) or "predicted" (the world-frame target's predicted position, the module docstring)
    around: Literal["last", "predicted"] = "last"
    # a candidate's colour similarity with the track's first box must be at least this (0: off)
    min_appearance: float = 0.0

    def __post_init__(self) -> None:
        where = "tracking.reacquire"
        require_positive(self, "max_s", "widen_s", where=where)
        require_in_range(self, "min_score", 0.0, 1.0, where=where)
        require_in_range(self, "min_appearance", 0.0, 1.0, where=where)
        require_integer(self, "frames", minimum=1, where=where)
        if not self.max_size_factor > 1.0:
            raise ValueError(
                f"tracking.reacquire.max_size_factor must be above 1, got {self.max_size_factor:g}"
            )


@dataclass(frozen=True)
class ReacquireDecision:
    """One processed frame of the search: the candidate taken (None: none eligible), its score,
    how many consistent candidates are counted, and ``state`` (``accepted``: re-acquired on
    ``candidate``; ``pending``: counted, not enough yet; ``refused``: ``why``)."""

    frame_index: int
    t_s: float  # the frame's capture time (companion clock)
    candidate: Box | None
    score: float | None
    candidates: int  # how many the tracker offered
    streak: int
    state: Literal["accepted", "pending", "refused"]
    why: str
    widen: float
    around: Box | None = None  # the box searched around (the reference of the choice)

    @property
    def accepted(self) -> bool:
        return self.state == "accepted"

    @property
    def reason(self) -> str:
        """The observation's ``reason``: :data:`REACQUIRED_REASON` or one of :data:`SEARCH_REASONS`."""
        return REACQUIRED_REASON if self.accepted else f"reacquire_{self.state}"


def decision_record(d: ReacquireDecision, needed: int) -> dict[str, Any]:
    """The payload of a ``reacquire`` flight-log record."""
    box = d.candidate
    return {
        "frame_index": d.frame_index,
        "status": "ACTIVE" if d.accepted else "LOST",
        "reason": d.reason,
        "candidate_xywh": None if box is None else [round(v, 3) for v in box.to_xywh()],
        "score": None if d.score is None or not math.isfinite(d.score) else round(d.score, 6),
        "candidates": d.candidates,
        "streak": d.streak,
        "needed": needed,
        "widen": round(d.widen, 4),
        "around_xywh": None if d.around is None else [round(v, 3) for v in d.around.to_xywh()],
        "state": d.state,
        "why": d.why,
    }


def _side(box: Box) -> float:
    return math.sqrt(max(box.area_px2, 0.0))


class Reacquirer:
    """The re-acquisition rule (the module docstring) over one search at a time."""

    def __init__(self, config: ReacquireConfig, gate: BoxGateConfig) -> None:
        self.config = config
        self.gate = gate
        self.searching = False
        self.t_begin_s = 0.0
        self.anchor: Box | None = None
        self._run: tuple[Box, float] | None = None  # the run's last candidate and its time
        self._streak = 0
        self._decisions: list[ReacquireDecision] = []
        #: ``around: predicted``: the predicted target box in a frame (None: none), set by the owner
        self.around_source: Callable[[Frame], Box | None] | None = None
        #: the box the current frame's candidates are sized against (None: ``anchor``)
        self.size_ref: Box | None = None
        self._template: np.ndarray | None = None  # the first box's colour histogram
        self._appearance: dict[int, list[float | None]] = {}  # frame -> each candidate's similarity

    def take_decisions(self) -> list[ReacquireDecision]:
        """The decisions made since the last call, oldest first (for the flight log)."""
        out, self._decisions = self._decisions, []
        return out

    def begin(self, anchor: Box, t_s: float) -> None:
        """Start searching at ``t_s`` for the target last accepted as ``anchor``."""
        self.searching = True
        self.t_begin_s = float(t_s)
        self.anchor = anchor
        self.size_ref = None
        self._run = None
        self._streak = 0

    def note_template(self, image: np.ndarray, box: Box) -> None:
        """A track starts on ``box`` in ``image``: its colour model (with ``min_appearance``)."""
        self._template = colour_histogram(image, box) if self.config.min_appearance > 0 else None

    def note_appearance(self, frame: Frame, candidates: list[TrackerOutput]) -> None:
        """Each candidate's colour similarity with the model, kept for :meth:`judge` of ``frame``."""
        if self._template is None:
            return
        hists = [colour_histogram(frame.image, c.box) if c.box.is_finite() else None for c in candidates]
        t = self._template
        self._appearance[frame.frame_index] = [None if h is None else similarity(t, h) for h in hists]

    def around(self, frame: Frame, last: Box) -> Box:
        """Where to search ``frame`` (``last``: the last accepted box drawn for its camera): the
        predicted box with ``around: predicted`` where there is one, else ``last``; the size
        reference of the frame's candidates follows."""
        moved = None
        if self.config.around == "predicted" and self.around_source is not None:
            moved = self.around_source(frame)
            if moved is not None and not (moved.is_finite() and moved.is_valid()):
                moved = None
        self.size_ref = moved
        return last if moved is None else moved

    def end(self) -> None:
        self.searching = False
        self._run = None
        self._streak = 0
        self._appearance.clear()  # the similarities of frames an abandoned search never judged

    def widen(self, t_s: float) -> float:
        """How far the search region has grown at ``t_s`` (0: the normal search, 1: the widest)."""
        return min(max((t_s - self.t_begin_s) / self.config.widen_s, 0.0), 1.0)

    def expired(self, t_s: float) -> bool:
        return self.searching and t_s - self.t_begin_s > self.config.max_s

    def _ineligible(self, c: TrackerOutput, looks: float | None = None) -> str:
        """Why candidate ``c`` (colour similarity ``looks``) cannot be the target ("" when it can)."""
        c_box, cfg = c.box, self.config
        if not (c_box.is_finite() and c_box.is_valid() and math.isfinite(c.score)):
            return "not a finite box"
        if c.score < cfg.min_score:
            return f"score {c.score:.2f} < {cfg.min_score:.2f}"
        ref = self.size_ref if self.size_ref is not None else self.anchor
        assert ref is not None
        ratio = _side(c_box) / max(_side(ref), 1e-9)
        if max(ratio, 1.0 / max(ratio, 1e-9)) > cfg.max_size_factor:
            return f"size x{ratio:.2f} of the last box (allowed x{cfg.max_size_factor:g})"
        if self._template is not None and (looks is None or looks < cfg.min_appearance):
            return (
                "appearance unknown"
                if looks is None
                else f"appearance {looks:.2f} < {cfg.min_appearance:.2f}"
            )
        return ""

    def judge(
        self, frame_index: int, t_s: float, candidates: list[TrackerOutput], reference: Box, widen: float
    ) -> ReacquireDecision:
        """The decision on one processed frame's ``candidates`` (best first); ``reference`` is
        the box searched around (:meth:`around`: the last accepted box drawn for this frame's
        camera attitude, or the predicted one)."""
        assert self.searching and self.anchor is not None

        def decide(box: Box | None, score: float | None, state: str, why: str) -> ReacquireDecision:
            d = ReacquireDecision(
                frame_index,
                t_s,
                box,
                score,
                len(candidates),
                self._streak,
                state,  # type: ignore[arg-type]
                why,
                widen,
                reference,
            )
            self._decisions.append(d)
            return d

        looks = self._appearance.pop(frame_index, None) or [None] * len(candidates)
        why_not = [self._ineligible(c, a) for c, a in zip(candidates, looks)]
        eligible = [c for c, w in zip(candidates, why_not) if not w]
        if not eligible:
            self._run, self._streak = None, 0
            if not candidates:
                return decide(None, None, "refused", "no candidate")
            best = candidates[0]
            return decide(best.box, best.score, "refused", why_not[0])
        ref = self._run[0] if self._run is not None else reference
        pick = min(eligible, key=lambda c: math.hypot(c.box.cx_px - ref.cx_px, c.box.cy_px - ref.cy_px))
        why = ""
        if self._run is not None:
            last, t_last = self._run
            why = jump_refusal(self.gate, last, pick.box, max(t_s - t_last, 0.0)) if last.area_px2 > 0 else ""
        self._streak = 1 if why else self._streak + 1
        self._run = (pick.box, t_s)
        if why:
            return decide(pick.box, pick.score, "refused", f"{why} from the last candidate: counting again")
        if self._streak >= self.config.frames:
            return decide(pick.box, pick.score, "accepted", f"{self._streak} consistent candidates")
        return decide(pick.box, pick.score, "pending", f"candidate {self._streak} of {self.config.frames}")


def redetect_into(
    tracker: Tracker,
    frame: Frame,
    around: Box,
    widen: float,
    into: list[TrackerOutput],
    clock: Clock,
    reacquirer: Reacquirer | None = None,
) -> tuple[None, None, str, float]:
    """One re-detection job (the pipeline's worker or its emulated run): ``tracker``'s candidates
    for ``frame`` appended to ``into`` (their colour checked by ``reacquirer``); returns ``(None,
    None, error, t_done)`` like a track job."""
    try:
        if tracker.needs_frame_index:
            tracker.set_frame_index(frame.frame_index)
        found = tracker.redetect(frame.image, around, widen)
        if reacquirer is not None:
            reacquirer.note_appearance(frame, found)
        into.extend(found)
        return None, None, "", clock.now_s()
    except Exception as exc:  # as a tracker failure: reported, the search goes on
        log.warning("re-detection failed on frame %d: %s: %s", frame.frame_index, type(exc).__name__, exc)
        return None, None, f"tracker_error: {type(exc).__name__}", clock.now_s()


def resume_tracker(tracker: Tracker, frame: Frame, box: Box) -> None:
    """The track goes on from the re-acquired ``box`` in ``frame``: put back on it with its
    template (``accepts_search_box``), else started again on it."""
    if tracker.needs_frame_index:
        tracker.set_frame_index(frame.frame_index)
    if tracker.accepts_search_box:
        tracker.set_search_box(box)
    else:
        tracker.init(frame.image, box)
