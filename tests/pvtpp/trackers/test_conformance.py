"""The same contract check over every registered tracker (Gymnasium ``check_env`` style):
:func:`pvtpp.trackers.conformance.check_tracker`, and that it catches broken trackers."""

import dataclasses

import numpy as np
import pytest

from pvtpp.registries import TRACKERS
from pvtpp.trackers import Tracker, load_tracker
from pvtpp.trackers.conformance import ConformanceError, check_tracker, default_sequence
from pvtpp.trackers.opencv import TrackerUnavailableError
from pvtpp.types import Box, TrackerOutput


@pytest.fixture(scope="module")
def seq():
    return default_sequence()


@pytest.mark.parametrize("tid", TRACKERS.ids())
def test_tracker_conformance(tid, seq):
    try:
        check_tracker(tid, *seq)
    except TrackerUnavailableError as exc:
        pytest.skip(str(exc))


def test_unknown_tracker_id_lists_known_ids():
    with pytest.raises(KeyError, match="siamrpn-tiny-v1"):
        load_tracker("siamrpn-tinny")


class _Still(Tracker):
    """Repeats the init box (conforms)."""

    def init(self, frame, box):
        self.box = box

    def track(self, frame):
        return TrackerOutput(self.box, 1.0)


class _Painter(_Still):
    def track(self, frame):
        frame[0, 0] = 255 - frame[0, 0]
        return super().track(frame)


class _Drifting(_Still):
    deterministic = True
    calls = 0

    def track(self, frame):
        _Drifting.calls += 1
        return TrackerOutput(dataclasses.replace(self.box, x_px=self.box.x_px + _Drifting.calls), 1.0)


class _Escaping(_Still):
    def track(self, frame):
        return TrackerOutput(Box(10_000.0, 10.0, 5.0, 5.0), 1.0)


class _Claims(_Still):
    provides_features = True


class _Wandering(_Still):
    """Declared non-deterministic, and its runs share nothing: each run walks its own way."""

    deterministic = False
    runs = 0

    def init(self, frame, box):
        super().init(frame, box)
        _Wandering.runs += 1
        self.step = 0

    def track(self, frame):
        self.step += 1
        shift = 25.0 * self.step * _Wandering.runs  # a later run moves away faster
        return TrackerOutput(dataclasses.replace(self.box, x_px=self.box.x_px + shift), 1.0)


def test_check_tracker_catches_breaches(seq):
    check_tracker(_Still, *seq)
    check_tracker(_Still(), *seq)  # an instance: no determinism check
    for cls, what in [
        (_Painter, "modified its frames"),
        (_Drifting, "deterministic, but boxes differ"),
        (_Escaping, "outside the image"),
        (_Claims, "provides_features but features"),
        (_Wandering, "three re-runs agree with a mean IoU of at most"),
    ]:
        with pytest.raises(ConformanceError, match=what):
            check_tracker(cls, *[list(x) for x in ([f.copy() for f in seq[0]], seq[1])])


def test_frames_are_not_modified(seq):
    frames = [f.copy() for f in seq[0]]
    check_tracker(load_tracker("opencv-mil"), *seq)  # it compares the frames before and after
    assert all(np.array_equal(a, b) for a, b in zip(frames, seq[0]))
