"""Hidden is not out of frame: the recorder marks a target whose centre is inside the image but
covered (OUT_OF_VIEW with no box) as in frame, and summary.json reports ``target_in_frame_ratio``
beside the unchanged ``target_in_view_ratio``."""

from __future__ import annotations

import dataclasses
import math

import pytest

from companion import wire
from missions.recorder import in_frame, truth_from_wire
from missions.records import FrameTruth
from missions.report import compute_summary
from tests.companion.test_target_state import header
from tests.missions.test_report import _log_lines, _truth, _write_log, records_of


def _gt(north: float, east: float, visibility: wire.Visibility) -> wire.GroundTruth:
    nan = math.nan
    return wire.GroundTruth(0, 0, nan, nan, nan, nan, visibility, 0.0, north, east, -0.75, 5.0)


# a camera 20 m up looking north, 40 deg down: the ground 23.8 m ahead is at the image centre
H = header(0, (0.0, 0.0, -20.0), 0.0, -40.0, 0.0)


def test_a_hidden_target_in_the_image_is_in_frame_one_behind_or_beside_is_not():
    assert in_frame(_gt(23.8, 0.0, wire.Visibility.OUT_OF_VIEW), H)  # under a tree, mid-image
    assert not in_frame(_gt(23.8, 60.0, wire.Visibility.OUT_OF_VIEW), H)  # far to the right
    assert not in_frame(_gt(-20.0, 0.0, wire.Visibility.OUT_OF_VIEW), H)  # behind the camera
    truth = truth_from_wire(_gt(23.8, 0.0, wire.Visibility.OUT_OF_VIEW), H)
    assert truth.in_frame and not truth.in_view
    assert FrameTruth.from_json(truth.to_json()) == truth
    assert truth_from_wire(_gt(23.8, 0.0, wire.Visibility.OUT_OF_VIEW), None).in_frame is None
    old = truth.to_json()
    del old["in_frame"]  # a run recorded before the key: unknown
    assert FrameTruth.from_json(old).in_frame is None


def test_the_summary_reports_the_in_frame_ratio_beside_the_in_view_one(tmp_path):
    truth = _truth(60, oov=range(40, 50))
    marked = [dataclasses.replace(t, in_frame=t.in_view or t.frame_index < 45) for t in truth]
    recs = records_of(_write_log(tmp_path / "f.jsonl", _log_lines(truth, 2, 0.0)))
    s, _ = compute_summary(marked, recs, init_box=truth[0].box, eval_frames=(0, 59), standoff_m=20.0)
    assert s["target_in_view_ratio"] == pytest.approx(50 / 60)
    assert s["target_in_frame_ratio"] == pytest.approx(55 / 60)
    s, _ = compute_summary(truth, recs, init_box=truth[0].box, eval_frames=(0, 59), standoff_m=20.0)
    assert s["target_in_frame_ratio"] is None  # not recorded
