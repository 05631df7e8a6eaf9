"""Re-detection and distractor awareness of the SiamRPN tracker (pvtpp.trackers.search)."""

import numpy as np
import pytest
import torch

import pvtpp
from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.models.siamrpn import PRESETS, SiamRPN
from pvtpp.trackers.search import DistractorMemory, SearchConfig
from pvtpp.trackers.siamrpn import SiamRPNTracker
from pvtpp.types import Box


def test_the_long_term_tracker_re_acquires_a_target_that_jumped_out_of_the_search_region():
    """The camera jerks 170 px: around its last box neither tracker sees the target; the long-term
    one then searches wide and finds it again, the plain one never does."""
    seq = generate_sequence(3, AerialConfig(n_frames=8))
    shift = 170
    ious: dict[str, list[float]] = {}
    for name in ("siamrpn-tiny-v1", "siamrpn-tiny-lt-v1"):
        tracker = pvtpp.load_tracker(name)
        tracker.init(seq.frames[0], seq.boxes[0])
        for f in seq.frames[1:5]:
            tracker.track(f)
        ious[name] = []
        for f, g in zip(seq.frames[5:], seq.boxes[5:]):
            out = tracker.track(np.roll(f, shift, axis=1))
            ious[name].append(out.box.iou(Box(g.x_px + shift, g.y_px, g.w_px, g.h_px)))
            assert tuple(tracker.features().search.shape) == (1, 256, 31, 31)  # wide or not
    plain, lt = np.array(ious["siamrpn-tiny-v1"]), np.array(ious["siamrpn-tiny-lt-v1"])
    assert (plain < 0.1).all(), plain.round(2)
    assert lt[0] < 0.1 and (lt[1:] > 0.5).all(), lt.round(2)  # lost on the jump, re-acquired next frame
    assert not tracker.lost


class _Scripted(SiamRPNTracker):
    """The tracker's own procedure on score maps written by the test (no network)."""

    def __init__(self, search: SearchConfig) -> None:
        torch.manual_seed(0)
        super().__init__(SiamRPN(PRESETS["siamrpn_tiny"]), search=search)
        self.peaks: list[tuple[int, int, float]] = []  # (row, column, score) of this frame

    def _network_template(self, z_crop):
        return torch.zeros(1, 256, 7, 7)

    def _network_track(self, x_crop):
        """Foreground scores as the network's softmax over (background, foreground) logits gives
        them (pysot's anchor-major order), no box deltas, a blank search feature."""
        a, s = self.anchor_num, self.score_size
        fg = torch.full((a, s, s), -8.0)
        for r, c, p in self.peaks:
            fg[:, r, c] = float(np.log(p / (1 - p)))
        logits = torch.stack([torch.zeros(a * s * s), fg.flatten()], dim=1)
        score = torch.softmax(logits, dim=1)[:, 1].numpy()
        return score, np.zeros((4, a * s * s), dtype=np.float32), torch.zeros(1, 256, 31, 31)


def test_a_look_alike_that_comes_alongside_does_not_take_the_track():
    """A look-alike closes in on the target (a separate, weaker peak each frame), then outscores it
    for one frame (the target half hidden): the plain tracker jumps to it, the distractor-aware
    one keeps the target, because the strong peak is where the remembered look-alike was heading."""
    frame = np.zeros((480, 640, 3), np.uint8)
    chosen = {}
    for aware in (False, True):
        tr = _Scripted(SearchConfig(distractor_aware=aware))
        tr.init(frame, Box(300.0, 220.0, 40.0, 40.0))
        centre = tr.score_size // 2
        for offset in (9, 8, 7, 6):
            tr.peaks = [(centre, centre, 0.99), (centre, centre + offset, 0.6)]
            assert tr.track(frame).box.cx_px == pytest.approx(319.5, abs=0.5)
        tr.peaks = [(centre, centre, 0.5), (centre, centre + 5, 0.999)]
        chosen[aware] = tr.track(frame)
        assert len(tr.distractors.items) == (1 if aware else 0)
    assert chosen[False].box.cx_px > 340 and chosen[False].score > 0.99  # took the look-alike
    assert chosen[True].box.cx_px == pytest.approx(319.5, abs=0.5)
    assert chosen[True].score == pytest.approx(0.5)  # the half-hidden target


def test_the_distractor_memory_follows_a_look_alike_and_forgets_it():
    mem = DistractorMemory(gate_px=20.0, max_unseen=2)
    for x in (100.0, 95.0, 90.0):
        mem.update([(x, 50.0)])
    assert len(mem.items) == 1 and mem.predictions()[0][0] < 90.0  # heading left
    mem.update([(300.0, 50.0)])  # far from the prediction: a second look-alike
    assert len(mem.items) == 2
    for _ in range(3):
        mem.update([])
    assert mem.items == []


def test_search_config_is_checked():
    with pytest.raises(ValueError, match="confidence_high"):
        SearchConfig(confidence_low=0.9, confidence_high=0.5)
    with pytest.raises(ValueError, match="lost_instance_size_px"):
        SearchConfig(lost_instance_size_px=100)
    with pytest.raises(ValueError, match="max_peaks"):
        SearchConfig(max_peaks=0)


def test_the_long_term_id_has_both_behaviours_on_by_default():
    """A mission or companion that names the id without settings builds its config_class()."""
    from pvtpp.registries import TRACKERS

    cfg = TRACKERS.load("siamrpn-tiny-lt").config_class()
    assert cfg.long_term and cfg.distractor_aware
    assert not pvtpp.load_tracker("default").search.long_term


def test_relative_scores_are_fractions_of_the_targets_own_init_frame_score():
    """A target the network localises but scores low (a person: 0.02-0.06) reads about 1 while it is
    held, and the plain score while the option is off."""
    frame = np.zeros((480, 640, 3), np.uint8)
    scores = {}
    for relative in (False, True):
        tr = _Scripted(SearchConfig(relative_score=relative))
        centre = tr.score_size // 2
        tr.peaks = [(centre, centre, 0.05)]  # what the init frame scores
        tr.init(frame, Box(300.0, 220.0, 40.0, 40.0))
        assert tr.center_pos.tolist() == [319.5, 239.5] and not tr.lost  # the reference pass moved nothing
        tr.peaks = [(centre, centre, 0.04)]
        scores[relative] = tr.track(frame).score
    assert scores[False] == pytest.approx(0.04, rel=1e-3)
    assert scores[True] == pytest.approx(0.8, rel=1e-3)


def test_redetect_finds_a_target_outside_the_normal_search_and_leaves_the_track_alone():
    """The camera jerks 170 px: the plain tracker's normal search misses the target; its wide
    re-detection around the last box finds it (the companion's re-acquisition), the narrow one
    does not, and neither moves the track."""
    seq = generate_sequence(3, AerialConfig(n_frames=8))
    shift = 170
    tracker = pvtpp.load_tracker("siamrpn-tiny-v1")
    assert tracker.can_redetect
    tracker.init(seq.frames[0], seq.boxes[0])
    for f in seq.frames[1:5]:
        last = tracker.track(f).box
    centre, size = tracker.center_pos.copy(), tracker.size.copy()
    frame, g = np.roll(seq.frames[5], shift, axis=1), seq.boxes[5]
    truth = Box(g.x_px + shift, g.y_px, g.w_px, g.h_px)
    wide = tracker.redetect(frame, last, 1.0)
    assert wide and wide[0].score > 0.6 and wide[0].box.iou(truth) > 0.5, wide[:2]
    narrow = tracker.redetect(frame, last, 0.0)
    assert all(c.box.iou(truth) < 0.1 for c in narrow), narrow
    assert (tracker.center_pos == centre).all() and (tracker.size == size).all()
    assert tracker.track(frame).box.iou(truth) < 0.1  # the normal search still misses it
