"""The box gate (companion.box_gate): a box that balloons or jumps is refused and the tracker is put
back on the last trusted box."""

import numpy as np
import pytest

import pvtpp
from companion.box_gate import (
    REFUSED_SCORE,
    BoxGate,
    BoxGateConfig,
    GateDecision,
    GatedTracker,
    jump_refusal,
    with_box_gate,
)
from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.trackers.base import Tracker
from pvtpp.types import Box, TrackerOutput

FPS = 30.0
RATE = BoxGateConfig().max_area_rate_per_s


def _car(cx: float, cy: float, w: float = 24.0, h: float = 40.0) -> Box:
    return Box(cx - w / 2, cy - h / 2, w, h)


def test_a_steady_and_a_turning_target_pass_a_jump_is_refused():
    gate = BoxGate(BoxGateConfig(enabled=True))
    gate.reset(_car(320, 240), 0.0)
    # a car drifting across the image and turning (its box 24x40 -> 40x30: area x1.25 in 2 s)
    t = 0.0
    for i in range(1, 40):
        t = i * 0.05
        k = i / 39
        box = _car(320 + 3 * i, 240 - i, 24 + 16 * k, 40 - 10 * k)
        assert gate.check(box, t) == GateDecision(box)
    last = gate.last
    assert last is not None
    # the turn90 flight's failure: a jump of 150-250 px onto the background
    d = gate.check(_car(last.cx_px + 240, last.cy_px - 70, 40, 30), t + 0.05)
    assert d.box is None and "jump" in d.why
    assert gate.last is last  # refused boxes are not remembered
    # the target moves on while boxes are refused: the allowance grows with the time since
    assert gate.check(_car(last.cx_px + 80, last.cy_px, 40, 30), t + 0.1).box is None
    assert gate.check(_car(last.cx_px + 80, last.cy_px, 40, 30), t + 0.4).box is not None


def test_a_ballooning_box_is_clamped_to_the_area_rate():
    """The turn90 flight's box grew x1.08 in area per 33 ms result (13x a second); the gate lets
    the area change by max_area_rate_per_s (1.5x) a second, centre and aspect kept."""
    gate = BoxGate(BoxGateConfig(enabled=True))
    gate.reset(_car(320, 240, 30, 30), 0.0)
    box = _car(320, 240, 30, 30)
    for i in range(1, 25):
        box = _car(320 + i, 240, box.w_px * 1.08**0.5, box.h_px * 1.08**0.5)
        d = gate.check(box, i / FPS)
        assert d.clamped and d.box is not None
        assert d.box.area_px2 == pytest.approx(900 * RATE ** (i / FPS))
        assert (d.box.cx_px, d.box.cy_px) == pytest.approx((box.cx_px, box.cy_px))
        assert d.box.w_px / d.box.h_px == pytest.approx(1.0)
        box = d.box  # the tracker was put back on the clamped box
    # and it shrinks no faster either
    small = _car(box.cx_px, box.cy_px, 5, 5)
    d = gate.check(small, 25 / FPS)
    assert (
        d.clamped and d.box is not None and d.box.area_px2 == pytest.approx(box.area_px2 / RATE ** (1 / FPS))
    )


class _Scripted(Tracker):
    """Returns the scripted boxes in turn (score 0.98, as the turn90 flight's wrong box had) and
    records where it was told to search."""

    name = "scripted"
    accepts_search_centre = True
    accepts_search_box = True

    def __init__(self, boxes):
        self.boxes = list(boxes)
        self.search_boxes: list[Box] = []

    def init(self, frame, box):
        pass

    def track(self, frame):
        return TrackerOutput(self.boxes.pop(0), 0.98)

    def set_search_centre(self, cx_px, cy_px):
        raise AssertionError("the gate restores centre and size together")

    def set_search_box(self, box):
        self.search_boxes.append(box)


def test_the_gated_tracker_refuses_the_jump_and_puts_the_tracker_back():
    boxes = [_car(320 + 2 * i, 240) for i in range(1, 6)] + [_car(560, 120), _car(332, 240, 48, 80)]
    inner = _Scripted(boxes)
    gated = with_box_gate(inner, BoxGateConfig(enabled=True), FPS)
    assert isinstance(gated, GatedTracker) and gated.needs_frame_index and gated.accepts_search_centre
    frame = np.zeros((480, 640, 3), np.uint8)
    gated.set_frame_index(0)
    gated.init(frame, _car(320, 240))
    scores = []
    for f in range(1, 8):
        gated.set_frame_index(f)
        scores.append(gated.track(frame).score)
    assert scores == [0.98] * 5 + [REFUSED_SCORE, 0.98]
    assert gated.refusals == 1 and gated.clamps == 1
    back, clamped = inner.search_boxes
    assert (back.cx_px, back.cy_px, back.w_px, back.h_px) == pytest.approx((330, 240, 24, 40))
    # the box after it is back on the car but 4x the area 2 frames later: clamped to RATE ** (2 / 30)
    assert (clamped.cx_px, clamped.cy_px) == pytest.approx((332, 240))
    assert clamped.area_px2 == pytest.approx(24 * 40 * RATE ** (2 / FPS))
    # switched off: the flight's tracker as it is
    assert with_box_gate(inner, BoxGateConfig(enabled=False), FPS) is inner


def test_the_gate_config_is_checked():
    with pytest.raises(ValueError, match="max_area_rate_per_s must be above 1"):
        BoxGateConfig(max_area_rate_per_s=1.0)
    with pytest.raises(ValueError, match="max_jump_sizes"):
        BoxGateConfig(max_jump_sizes=0.0)


def test_siamrpn_put_back_on_a_box_tracks_at_that_scale_again():
    """A SiamRPN whose box has ballooned (its search region at 4x the target's size) loses the
    target's scale; set_search_box puts centre and size back, and it tracks again."""
    seq = generate_sequence(3, AerialConfig(n_frames=12))
    results = {}
    for restored in (False, True):
        tracker = pvtpp.load_tracker("default")
        tracker.init(seq.frames[0], seq.boxes[0])
        for f in seq.frames[1:6]:
            tracker.track(f)
        g = seq.boxes[5]
        tracker.set_search_box(Box(g.cx_px - 2.5 * g.w_px, g.cy_px - 2.5 * g.h_px, 5 * g.w_px, 5 * g.h_px))
        if restored:
            tracker.set_search_box(g)
            assert tuple(tracker.size) == pytest.approx((g.w_px, g.h_px))
        results[restored] = tracker.track(seq.frames[6]).box.iou(seq.boxes[6])
    assert results[False] < 0.3 < 0.6 < results[True], results
    with pytest.raises(ValueError, match="set_search_box"):
        tracker.set_search_box(Box(0.0, 0.0, 0.0, 5.0))


def test_the_companion_config_takes_the_gate_and_checks_it():
    from companion.config import CompanionConfig
    from pvtpp.config import ConfigError, load_config

    c = load_config(
        CompanionConfig, overrides=["tracking.box_gate.enabled=true", "tracking.box_gate.max_jump_sizes=2"]
    )
    assert c.tracking.box_gate == BoxGateConfig(enabled=True, max_jump_sizes=2.0)
    assert CompanionConfig().tracking.box_gate.enabled is True  # on by default (docs/missions.md)
    with pytest.raises(ConfigError, match="max_area_rate_per_s"):
        load_config(CompanionConfig, overrides=["tracking.box_gate.max_area_rate_per_s=0.5"])


def test_a_tracker_that_cannot_be_put_back_on_a_box_says_so_and_the_gate_moves_only_its_centre():
    """The capability is declared, not probed: a tracker without it refuses ``set_search_box``;
    behind the gate, a refused box puts a centre-only tracker back on the accepted centre."""

    class CentreOnly(Tracker):
        name = "centre-only"
        accepts_search_centre = True

        def __init__(self, boxes):
            self.boxes = list(boxes)
            self.centres = []

        def init(self, frame, box):
            pass

        def track(self, frame):
            return TrackerOutput(self.boxes.pop(0), 0.98)

        def set_search_centre(self, cx_px, cy_px):
            self.centres.append((cx_px, cy_px))

    start = _car(100, 100)
    inner = CentreOnly([_car(400, 300)])  # a jump of ~13 sizes in one frame: refused
    assert not inner.accepts_search_box
    with pytest.raises(NotImplementedError, match="cannot be put back on a box"):
        inner.set_search_box(start)
    gated = with_box_gate(inner, BoxGateConfig(enabled=True), FPS)
    assert not gated.accepts_search_box
    frame = np.zeros((480, 640, 3), np.uint8)
    gated.set_frame_index(0)
    gated.init(frame, start)
    gated.set_frame_index(1)
    assert gated.track(frame).score == REFUSED_SCORE
    assert inner.centres == [(start.cx_px, start.cy_px)]


def test_the_canopy_stops_distractor_stays_out_a_tenth_of_a_second_after_its_refusal():
    """canopy-stop at ~45 ms: from a 24 x 30 px box the peak jumps ~1.9 sizes (36, -36 px); refused
    two frames later (allowed 1 + 10 x 0.067 = 1.67), it came in one frame after that at the
    allowance of 10 sizes a second (2.0); the default 5 a second (1.5) keeps it out."""
    last, jumped = Box(317.0, 215.0, 24.0, 30.0), Box(353.0, 177.0, 23.0, 34.0)
    assert BoxGateConfig().max_jump_sizes_per_s == 5.0
    assert jump_refusal(BoxGateConfig(), last, jumped, 0.1)
    assert not jump_refusal(BoxGateConfig(max_jump_sizes_per_s=10.0), last, jumped, 0.1)
    assert jump_refusal(BoxGateConfig(max_jump_sizes_per_s=10.0), last, jumped, 2 / 30)
