"""The one record model: golden bytes of both writers, the one reader on old and bad files."""

import json
import math

import numpy as np
import pytest

from pvtpp.bench.rawio import read_raw_jsonl, write_raw_jsonl
from pvtpp.records.flightlog import FlightLogWriter, FlightRecord, Forecast, read_flight_log
from pvtpp.records.raw import RawFormatError, RawSequence

# written by the flight-log and raw-results writers before they were one (commit e1ef279)
GOLDEN_FLIGHT = [
    '{"type":"header","schema":"pvtpp.raw","version":1,"video":"flight","tracker":"blob","fps":30.0,"meta":{"format":"pvtpp-flightlog/1","clock":"VirtualClock"}}',
    '{"type":"result","frame_index":3,"t_capture_s":0.1,"t_start_s":0.1,"t_done_s":0.145,"box_xywh":[10.0,20.0,30.0,40.0],"score":0.875,"status":"ACTIVE","valid":true,"reason":"","predictions":[{"target_frame":4,"box_xywh":[11.0,20.5,30.0,40.0],"t_made_s":0.145}],"predictor_latency_s":0.0,"pred_frame":4,"pred_box_xywh":[11.0,20.5,30.0,40.0],"pred_source":"predictor","commands":[{"type":"gimbal_rate","pitch_dps":1.5}],"vehicle":{"down_m":-20.0},"gimbal":{"pitch_deg":-30.0,"yaw_deg":0.0},"gt_xywh":null,"gt_pred_xywh":null,"cle_px":null,"cle_pred_px":null,"clock_offset_s":0.0}',
    '{"type":"flight_frame","frame_index":4,"t_capture_s":0.1333,"t_start_s":0.145,"t_done_s":0.19,"box_xywh":null,"score":0.0,"status":"COASTING","valid":false,"reason":"tracker error","predictions":[],"predictor_latency_s":0.0,"pred_frame":null,"pred_box_xywh":null,"pred_source":null,"vehicle":{},"gimbal":{},"gt_xywh":null,"gt_pred_xywh":null,"cle_px":null,"cle_pred_px":null,"clock_offset_s":0.0}',
    '{"type":"prediction","target_frame":6,"box_xywh":[12.123457,21.0,30.0,40.0],"t_made_s":0.2,"based_on_frame":4}',
]
GOLDEN_RAW = [
    '{"type":"header","schema":"pvtpp.raw","version":1,"video":"v","tracker":"t","fps":30.0,"meta":{"seed":0}}',
    '{"type":"result","frame_index":0,"t_start_s":0.0,"t_done_s":0.03,"box_xywh":[1.0,2.0,3.0,4.0],"score":1.0}',
    '{"type":"result","frame_index":2,"t_start_s":0.07,"t_done_s":0.15,"box_xywh":[2.0,3.0,4.0,5.5],"score":0.5,"predictions":[{"target_frame":4,"box_xywh":[9.0,9.0,9.0,9.0],"t_made_s":0.12}]}',
    '{"type":"prediction","target_frame":6,"box_xywh":[8.0,8.0,8.0,8.0],"t_made_s":0.21,"based_on_frame":5}',
]


def test_a_flight_log_is_written_byte_for_byte_as_before(tmp_path):
    p = tmp_path / "f.jsonl"
    with FlightLogWriter(p, {"clock": "VirtualClock"}, tracker="blob", fps=30) as w:
        w.write(
            FlightRecord(
                3,
                0.1,
                0.1,
                0.145,
                [10.0, 20.0, 30.0, 40.0],
                0.875,
                "ACTIVE",
                predictions=(Forecast(4.0, (11.0, 20.5, 30.0, 40.0), 0.145, 3),),
                pred_frame=4,
                pred_box_xywh=[11.0, 20.5, 30.0, 40.0],
                pred_source="predictor",
                commands=[{"type": "gimbal_rate", "pitch_dps": 1.5}],
                vehicle={"down_m": -20.0},
                gimbal={"pitch_deg": -30.0, "yaw_deg": 0.0},
            )
        )
        w.write(
            FlightRecord(4, 0.1333, 0.145, 0.19, None, None, "COASTING", valid=False, reason="tracker error")
        )
        w.write_prediction(6, [12.123456789, 21.0, 30.0, 40.0], 0.2000000001234, 4)
        assert (w.n_records, w.n_predictions) == (2, 1)
    assert p.read_text().splitlines() == GOLDEN_FLIGHT
    with FlightLogWriter(p) as w:  # reopened: appends, no second header
        w.write_prediction(7, [1.0, 2.0, 3.0, 4.0], 0.25, 4)
    assert p.read_text().splitlines()[:4] == GOLDEN_FLIGHT and len(p.read_text().splitlines()) == 5
    back = read_flight_log(p)
    # the reader gives back the records that were written, and their lines
    assert [r.to_json() for r in back.records] == GOLDEN_FLIGHT[1:3]
    assert [(f.target_frame, f.box_xywh, f.based_on_frame) for f in back.forecasts] == [
        (6.0, (12.123457, 21.0, 30.0, 40.0), 4),
        (7.0, (1.0, 2.0, 3.0, 4.0), 4),
    ]
    assert back.records[1].box is None and back.records[0].forecasts[0].box.x_px == 11.0


def test_raw_results_are_written_byte_for_byte_as_before_and_read_back(tmp_path):
    raw = RawSequence(
        video="v",
        tracker="t",
        fps=30.0,
        frame_index=[0, 2],
        t_start_s=[0.0, 0.07],
        t_done_s=[0.03, 0.15],
        boxes_xywh=[[1, 2, 3, 4], [2, 3, 4, 5.5]],
        scores=[1, 0.5],
        forecast_target=[4, 6],
        forecast_boxes_xywh=[[9, 9, 9, 9], [8, 8, 8, 8]],
        forecast_t_made_s=[0.12, 0.21],
        forecast_based_on=[2, 5],
        meta={"seed": 0},
    )
    p = write_raw_jsonl(raw, tmp_path / "v.jsonl")
    assert p.read_text().splitlines() == GOLDEN_RAW
    back = read_raw_jsonl(p)
    assert back.forecast_based_on.tolist() == [2, 5] and back.boxes_xywh[1, 3] == 5.5
    # a raw file is a flight log without flight fields: the flight reader reads it too
    flight = read_flight_log(p)
    assert [r.frame_index for r in flight.records] == [0, 2] and flight.records[1].status == ""
    assert flight.records[1].t_capture_s == 0.07  # no capture time: the start time stands in


def test_a_flight_log_is_its_raw_results_plus_the_frames_without_a_box(tmp_path):
    p = tmp_path / "f.jsonl"
    p.write_text("\n".join(GOLDEN_FLIGHT) + "\n")
    raw = read_flight_log(p).to_raw()
    assert raw.frame_index.tolist() == [3] and raw.video == "flight" and raw.tracker == "blob"
    assert raw.forecast_target.tolist() == [4, 6] and raw.forecast_based_on.tolist() == [3, 4]
    assert [r["type"] for r in raw.other_records] == ["flight_frame"]
    assert raw.meta["format"] == "pvtpp-flightlog/1"


def test_older_flight_logs_still_read(tmp_path):
    """No header, no ``type``, the aliases ``box`` / ``raw_box_xywh`` / ``forecasts``, a box as an
    object, a null inside a box, a forecast without a time."""
    lines = [
        {"frame_index": 0, "t_start_s": 0.0, "t_done_s": 0.04, "box": [1, 2, 3, 4], "score": 0.5},
        {
            "frame_index": 2,
            "t_start_s": 0.07,
            "t_done_s": 0.1,
            "raw_box_xywh": {"x_px": 5, "y_px": 6, "w_px": 7, "h_px": 8},
            "forecasts": {"target_frame": 3, "box": [9, 9, 9, 9]},
        },
        {
            "frame_index": 4,
            "t_start_s": 0.14,
            "t_done_s": 0.17,
            "box_xywh": [1, None, 3, 4],
            "extra_thing": 1,
        },
        {"event": "mode change"},
    ]
    p = tmp_path / "old.jsonl"
    p.write_text("".join(json.dumps(d) + "\n" for d in lines))
    log = read_flight_log(p)
    assert log.header == {} and [r.frame_index for r in log.records] == [0, 2, 4]
    r0, r2, r4 = log.records
    assert r0.box_xywh == [1.0, 2.0, 3.0, 4.0] and r0.t_capture_s == 0.0 and r0.status == ""
    assert r2.box.w_px == 7.0 and r2.score is None
    (fc,) = r2.forecasts
    assert (
        fc.target_frame == 3.0 and fc.box.x_px == 9.0 and math.isnan(fc.t_made_s) and fc.based_on_frame == 2
    )
    assert r4.box is None and r4.extra == {"extra_thing": 1}
    assert log.other_records == ({"event": "mode change"},)
    with pytest.raises(RawFormatError, match=r"old.jsonl:1: expected a 'pvtpp.raw' header"):
        read_flight_log(p, require_header=True)
    with pytest.raises(RawFormatError, match=r"old.jsonl: no 'pvtpp.raw' header"):
        log.to_raw()


@pytest.mark.parametrize(
    ("line", "needle"),
    [
        (
            '{"type":"result","frame_index":"3","t_start_s":0,"t_done_s":0.1,"box_xywh":[1,2,3,4],"score":1}',
            r"f.jsonl:2: field 'frame_index' has the wrong type \('3'\)",
        ),
        (
            '{"type":"result","frame_index":3,"t_start_s":0,"t_done_s":0.1,"box_xywh":[1,2,3],"score":1}',
            r"f.jsonl:2: box_xywh must be 4 numbers",
        ),
        (
            '{"type":"result","frame_index":3,"t_start_s":0,"t_done_s":0.1,"box_xywh":null,"score":1}',
            r"f.jsonl:2: field 'box_xywh' has the wrong type \(None\)",
        ),
        (
            '{"type":"result","frame_index":3,"t_start_s":0,"t_done_s":0.1,"box_xywh":[1,2,3,4]}',
            r"f.jsonl:2: missing field 'score'",
        ),
        (
            '{"type":"prediction","target_frame":2.5,"box_xywh":[1,2,3,4],"t_made_s":0.1,"based_on_frame":0}',
            r"f.jsonl:2: field 'target_frame' is not a frame index \(2.5\)",
        ),
        (
            '{"type":"flight_frame","frame_index":3,"t_start_s":0,"t_done_s":0.1,"box_xywh":null,"wat":1}',
            r"f.jsonl:2: unknown field 'wat'",
        ),
        ("[1, 2]", r"f.jsonl:2: a record must be a JSON object, got list"),
        (
            '{"type":"header","schema":"pvtpp.raw","version":1,"video":"v","tracker":"t","fps":30}',
            r"f.jsonl:2: a second header",
        ),
        ("", r"f.jsonl:2: empty line"),
        ('{"type": "result", "frame', r"f.jsonl:2: not valid JSON"),
    ],
)
def test_bad_lines_are_errors_naming_file_and_line(tmp_path, line, needle):
    p = tmp_path / "f.jsonl"
    p.write_text(GOLDEN_RAW[0] + "\n" + line + "\n" + GOLDEN_RAW[1] + "\n")
    with pytest.raises(RawFormatError, match=needle):
        read_flight_log(p)


def test_nan_boxes_and_truncated_tails(tmp_path, caplog):
    p = tmp_path / "f.jsonl"
    nan_line = GOLDEN_RAW[2].replace("[2.0,3.0,4.0,5.5]", "[2.0,NaN,4.0,5.5]")
    p.write_text("\n".join([GOLDEN_RAW[0], GOLDEN_RAW[1], nan_line]) + "\n")
    assert read_flight_log(p).records[1].box is None  # the flight's view: no usable box
    with pytest.raises(
        RawFormatError, match=r"f.jsonl: video 'v': row 1: box \[2.0, nan, 4.0, 5.5\] is not finite"
    ):
        read_raw_jsonl(p)  # the benchmark's view: an error
    p.write_text("\n".join(GOLDEN_RAW[:3]) + "\n" + GOLDEN_RAW[3][:30])
    log = read_flight_log(p)
    assert log.truncated_tail and log.truncated_line == (4, 30) and len(log.records) == 2
    assert "f.jsonl:4: truncated last record ignored" in caplog.text
    with pytest.raises(RawFormatError, match=r"f.jsonl:4: truncated last record"):
        read_flight_log(p, allow_truncated=False)
    p.write_text("\n".join(GOLDEN_RAW))  # a complete last record without its newline is kept
    assert not read_flight_log(p).truncated_tail and np.array_equal(read_raw_jsonl(p).forecast_target, [4, 6])


def test_a_null_inside_a_box_is_an_error_in_a_typed_record_and_no_box_in_an_older_one(tmp_path):
    p = tmp_path / "f.jsonl"
    p.write_text(
        GOLDEN_RAW[0] + "\n" + GOLDEN_RAW[1].replace("[1.0,2.0,3.0,4.0]", "[1.0,null,3.0,4.0]") + "\n"
    )
    with pytest.raises(RawFormatError, match=r"f.jsonl:2: box_xywh must be 4 numbers"):
        read_flight_log(p)
    older = '{"frame_index":0,"t_start_s":0,"t_done_s":0.1,"box_xywh":[1,2,3,4],"predictions":[{"target_frame":1,"box":null}]}'
    p.write_text(older + "\n")
    (rec,) = read_flight_log(p).records
    assert rec.forecasts[0].box is None and math.isnan(rec.forecasts[0].t_made_s)
