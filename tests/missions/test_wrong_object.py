"""Wrong-object time: in-view frames while the tracker's latest box is on something else, a key of
summary.json and a column of the comparison table."""

import json

import pytest

from missions.compare import TABLE_COLUMNS, table_rows
from missions.flight import FlightState
from missions.launch import FLIGHT_LOG, GROUND_TRUTH
from missions.records import TruthWriter
from missions.recovery import run_wrong_object, tracked_wrong_object
from missions.summary import summarize_run
from tests.missions.test_parallel_recovery import _spec
from tests.missions.test_report import _log_lines, _truth, _write_log, records_of


def _run_dir(tmp_path, truth, wrong_records=(4, 5), latency_frames=2):
    tmp_path.mkdir(exist_ok=True)
    with TruthWriter(tmp_path / GROUND_TRUTH) as w:
        for t in truth:
            w.write(t)
    lines = _log_lines(truth, latency_frames, 0.0)
    for i in wrong_records:  # these results were 500 px off: another object
        rec = json.loads(lines[i])
        rec["box_xywh"][0] += 500.0
        lines[i] = json.dumps(rec)
    _write_log(tmp_path / FLIGHT_LOG, lines)
    return tmp_path


def test_frames_on_a_wrong_tracker_box_count_until_the_next_result(tmp_path):
    truth = _truth(30, oov=range(20, 25))
    run = _run_dir(tmp_path, truth)
    w = tracked_wrong_object(truth, records_of(run / FLIGHT_LOG))
    # the results for frames 8 and 10 were off: frames 8..11 (until the result for frame 12)
    assert w.frames == 4 and w.time_s == pytest.approx(4 / 30) and w.ratio == pytest.approx(4 / 25)
    # in view but before the first result: nothing to judge; a clean run has none
    assert tracked_wrong_object(truth, []).frames == 0
    clean = tracked_wrong_object(
        truth, records_of(_run_dir(tmp_path / "b", truth, wrong_records=()) / FLIGHT_LOG)
    )
    assert clean.frames == 0 and clean.ratio == 0.0


def test_summary_json_has_the_wrong_object_time_and_the_table_shows_it(tmp_path):
    truth = _truth(30)
    run = _run_dir(tmp_path, truth)
    state = FlightState(acquisition_frame=0, acquisition_box=truth[0].box)
    s = summarize_run(_spec(), run, state, None)
    assert s["wrong_object"] == {"frames": 4, "time_s": pytest.approx(4 / 30), "ratio": pytest.approx(4 / 30)}
    assert json.loads((run / "summary.json").read_text())["wrong_object"]["frames"] == 4
    assert run_wrong_object(run, s).frames == 4  # the recovery table reads the key
    assert "wrong_object.time_s" in TABLE_COLUMNS
    assert table_rows([(_spec(), s)])[0]["wrong_object.time_s"] == pytest.approx(4 / 30)
    # nothing evaluated (no acquisition): unknown, not zero
    empty = summarize_run(_spec(), run, FlightState(), None)
    assert empty["wrong_object"] is None
