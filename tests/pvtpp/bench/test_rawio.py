import os
import pickle

import numpy as np
import pytest

from pvtpp.bench.rawio import read_raw, read_raw_jsonl, write_raw_jsonl
from pvtpp.records.jsonl import RecordWriter
from pvtpp.records.official import read_official_pickle, restricted_load, write_official_pickle
from pvtpp.records.raw import RawFormatError, RawSequence
from pvtpp.types import Box, Prediction, PredictionSource, TrackResult


def _raw(**kw):
    base = dict(
        video="v",
        tracker="t",
        fps=30.0,
        frame_index=[0, 2, 5],
        t_start_s=[0.0, 0.07, 0.17],
        t_done_s=[0.03, 0.15, 0.2],
        boxes_xywh=[[1, 2, 3, 4], [2, 3, 4, 5], [3, 4, 5, 6]],
        scores=[1, 0.5, 0.7],
        forecast_target=[4, 6],
        forecast_boxes_xywh=[[9, 9, 9, 9], [8, 8, 8, 8]],
        forecast_t_made_s=[0.12, 0.21],
        forecast_based_on=[2, 5],
    )
    base.update(kw)
    return RawSequence(**base)


def _same(a, b):
    for name in (
        "frame_index",
        "t_start_s",
        "t_done_s",
        "boxes_xywh",
        "forecast_target",
        "forecast_t_made_s",
    ):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_jsonl_round_trip_and_writer_flushes_each_record(tmp_path):
    raw = _raw()
    back = read_raw_jsonl(write_raw_jsonl(raw, tmp_path / "v.jsonl"))
    _same(raw, back)
    assert back.forecast_based_on.tolist() == [2, 5] and not back.truncated_tail
    p = tmp_path / "live.jsonl"
    w = RecordWriter(p, "live", "trk", 30)
    w.write_result(TrackResult(0, Box(1, 2, 3, 4), 1.0, 0.0, 0.02))
    w.write_result(
        TrackResult(1, Box(1, 2, 3, 4), 0.9, 0.034, 0.06),
        [Prediction(3, Box(5, 5, 5, 5), PredictionSource.PREDICTOR, 1, 0.065)],
    )
    w.write_record("telemetry", {"t_s": 0.07, "alt_m": 12.0})
    # nothing closed yet: a reader sees every record already (flushed per line)
    mid = read_raw_jsonl(p)
    assert mid.frame_index.tolist() == [0, 1] and mid.forecast_target.tolist() == [3]
    assert mid.other_records[0]["alt_m"] == 12.0
    w.close()


def test_truncated_last_line_is_reported_not_hidden(tmp_path, caplog):
    p = write_raw_jsonl(_raw(), tmp_path / "v.jsonl")
    text = p.read_text()
    p.write_text(text[: len(text) - 25])
    back = read_raw_jsonl(p)
    assert back.truncated_tail
    assert back.n_results == 2 and back.frame_index.tolist() == [0, 2]
    assert "truncated" in caplog.text
    with pytest.raises(RawFormatError, match="v.jsonl:4: truncated"):
        read_raw_jsonl(p, allow_truncated=False)


def test_bad_jsonl_lines_name_the_line(tmp_path):
    p = write_raw_jsonl(_raw(), tmp_path / "v.jsonl")
    lines = p.read_text().splitlines()
    lines[2] = lines[2].replace('"box_xywh":[2.0,3.0,4.0,5.0]', '"box_xywh":[2.0,3.0,-4.0,5.0]')
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(RawFormatError, match="row 1: box .* negative size"):
        read_raw_jsonl(p)
    lines[2] = "{not json"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(RawFormatError, match="v.jsonl:3: not valid JSON"):
        read_raw_jsonl(p)
    p.write_text('{"type":"result"}\n')
    with pytest.raises(RawFormatError, match="v.jsonl:1: expected a 'pvtpp.raw' header"):
        read_raw_jsonl(p)


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (dict(t_done_s=[0.03, 0.15, 0.1], t_start_s=[0.0, 0.07, 0.09]), "row 2: timestamp .* goes backwards"),
        (dict(boxes_xywh=[[1, 2, 3, 4], [np.nan, 3, 4, 5], [3, 4, 5, 6]]), "row 1: box .* not finite"),
        (dict(frame_index=[0, 2, 2]), "row 2: frame index 2 does not increase"),
        (dict(scores=[1, 1]), "scores has 2 rows"),
    ],
)
def test_validation_errors(change, needle):
    with pytest.raises(RawFormatError, match=needle):
        _raw(**change)


def test_official_vanilla_pickle_round_trip(tmp_path):
    raw = _raw(
        forecast_target=[], forecast_boxes_xywh=np.zeros((0, 4)), forecast_t_made_s=[], forecast_based_on=[]
    )
    p = write_official_pickle(raw, tmp_path / "trk" / "v.pkl")
    with open(p, "rb") as f:
        obj = pickle.load(f)
    assert sorted(obj) == ["input_fidx", "results_raw", "runtime", "timestamps"]
    assert obj["runtime"] == pytest.approx([0.03, 0.08, 0.03])
    back = read_official_pickle(p)
    assert back.tracker == "trk" and back.video == "v"
    _same(raw, back)


def test_official_predictive_pickle(tmp_path):
    raw = _raw()
    p = write_official_pickle(raw, tmp_path / "trk" / "v.pkl")
    with open(p, "rb") as f:
        obj = pickle.load(f)
    # official σ=0 semantics: only forecasts made before the target frame's time survive
    assert obj["results_raw_p"]["boxes_eva"] == {"4": [9.0, 9.0, 9.0, 9.0]}
    assert obj["results_raw_p"]["time"] == {"4": 0.12}
    _same(raw, read_raw(p))
    # a pickle as the official code writes it (no forecasts_all): read from boxes_eva / time
    del obj["results_raw_p"]["forecasts_all"]
    obj["results_raw_t"] = [np.array(b) for b in obj["results_raw_t"]]
    p2 = tmp_path / "trk" / "w.pkl"
    p2.write_bytes(pickle.dumps(obj))
    back = read_official_pickle(p2)
    assert back.forecast_target.tolist() == [4] and back.forecast_t_made_s.tolist() == [0.12]


class Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


def test_hostile_and_truncated_pickles_are_refused(tmp_path):
    with pytest.raises(RawFormatError, match="refused to load (posix|os|nt).system"):
        restricted_load(pickle.dumps({"results_raw": [Evil()]}), "x.pkl")
    p = tmp_path / "t" / "v.pkl"
    p.parent.mkdir()
    p.write_bytes(pickle.dumps({"timestamps": [1.0] * 100})[:-7])
    with pytest.raises(RawFormatError, match="v.pkl: not a readable pickle"):
        read_official_pickle(p)
    p.write_bytes(
        pickle.dumps(
            {"results_raw": [[1, 2, 3, 4]], "timestamps": [0.0, 1.0], "input_fidx": [0], "runtime": [0]}
        )
    )
    with pytest.raises(RawFormatError, match="'results_raw' has 1 rows but 'timestamps' has 2"):
        read_official_pickle(p)
    p.write_bytes(pickle.dumps({"foo": 1}))
    with pytest.raises(RawFormatError, match="neither the vanilla"):
        read_official_pickle(p)
    # numpy arrays and scalars are fine
    assert restricted_load(pickle.dumps({"a": np.arange(3.0), "b": np.float32(2)}))["b"] == 2
