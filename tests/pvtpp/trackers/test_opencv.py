import numpy as np
import pytest

from pvtpp.data.aerial import AerialConfig, generate_sequence
from pvtpp.trackers.opencv import OpenCVTracker, TrackerUnavailableError, available_kinds
from pvtpp.types import Box


def test_mil_is_available_in_the_base_wheel_and_follows_a_target():
    assert "mil" in available_kinds()
    seq = generate_sequence(
        6, AerialConfig(n_frames=15, blur_prob=0.0, zoom_range=(1.8, 2.2), person_prob=0.0)
    )
    tr = OpenCVTracker("mil")
    tr.init(seq.frames[0], seq.boxes[0])
    ious = [tr.track(f).box.iou(g) for f, g in zip(seq.frames[1:], seq.boxes[1:])]
    assert np.mean(ious) > 0.5
    assert not tr.deterministic


def test_contrib_kinds_are_detected_at_run_time():
    import cv2

    for kind in ("kcf", "csrt", "mosse"):
        if kind in available_kinds():
            OpenCVTracker(kind)  # constructs on a contrib build
        else:
            with pytest.raises(TrackerUnavailableError, match="opencv-contrib-python-headless"):
                OpenCVTracker(kind)
    assert cv2.__version__


def test_bad_use_is_reported():
    with pytest.raises(ValueError, match="unknown OpenCV tracker kind 'goturn'"):
        OpenCVTracker("goturn")
    with pytest.raises(ValueError, match="no checkpoint"):
        OpenCVTracker("mil", checkpoint="x.pth")
    tr = OpenCVTracker("mil")
    with pytest.raises(RuntimeError, match="before init"):
        tr.track(np.zeros((20, 20, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        tr.init(np.zeros((20, 20), np.uint8), Box(1, 1, 5, 5))
