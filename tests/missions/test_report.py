import json
import math

import pytest

from missions.records import FrameTruth, TruthWriter, read_flight, read_truth
from missions.report import compute_summary, pair_frames, plot_cle, plot_trajectories, write_json
from pvtpp.records.raw import RawFormatError
from pvtpp.types import Box

FPS = 30.0


def records_of(path, problems=None):
    return read_flight(path, problems)[0]


def _truth(n=60, oov=()):
    out = []
    for i in range(n):
        box = None if i in oov else Box(100.0 + 2 * i, 200.0, 40.0, 20.0)
        out.append(
            FrameTruth(
                frame_index=i,
                t_s=i / FPS,
                box=box,
                visibility="OUT_OF_VIEW" if box is None else "IN_VIEW",
                visible_fraction=0.0 if box is None else 1.0,
                target_ned_m=(float(i), 0.0, 0.0),
                vehicle_ned_m=(float(i) - 23.0, 0.0, -25.0),  # 23 m behind: 3 m off a 20 m standoff
                image_wh_px=(640, 480),
            )
        )
    return out


def _log_lines(truth, latency_frames=2, offset_px=5.0, predict=False):
    """The tracker takes frame f at f/FPS and is done latency_frames later; it reports gt + offset."""
    lines = []
    f = 0
    while f < len(truth):
        t0 = f / FPS
        t1 = (f + latency_frames) / FPS
        gt = truth[f].box
        rec = {
            "frame_index": f,
            "t_capture_s": t0,
            "t_start_s": t0,
            "t_done_s": t1,
            "box_xywh": None if gt is None else [gt.x_px + offset_px, gt.y_px, gt.w_px, gt.h_px],
            "score": 0.9,
        }
        if predict:
            rec["predictions"] = [
                {
                    "target_frame": f + k,
                    "box_xywh": [100.0 + 2 * (f + k) + offset_px, 200.0, 40.0, 20.0],
                    "t_made_s": t1,
                }
                for k in range(latency_frames, 2 * latency_frames + 1)
            ]
        lines.append(json.dumps(rec))
        f += latency_frames
    return lines


def _write_log(path, lines, truncate_last=False):
    text = "\n".join(lines) + "\n"
    if truncate_last:
        text = text[: -len(lines[-1]) // 2]
    path.write_text(text)
    return path


def test_pairing_uses_latest_available_output(tmp_path):
    truth = _truth(20)
    recs = records_of(_write_log(tmp_path / "f.jsonl", _log_lines(truth, 2, 0.0)))
    init = truth[0].box
    pairs = pair_frames(truth, recs, init)
    # frames 0 and 1 are before the first output (done at 2/30): init box
    assert [p.source for p in pairs[:3]] == ["init", "init", "raw"]
    # frame 5 (t=5/30) sees the output of frame 2 (done 4/30): 3 frames stale = 6 px
    assert pairs[5].cle_px == pytest.approx(6.0)
    assert pairs[4].cle_px == pytest.approx(4.0)


def test_summary_numbers_from_a_synthetic_log(tmp_path):
    truth = _truth(60, oov=range(40, 50))
    recs = records_of(_write_log(tmp_path / "f.jsonl", _log_lines(truth, 2, 0.0)))
    s, pairs = compute_summary(truth, recs, init_box=truth[0].box, eval_frames=(0, 59), standoff_m=20.0)
    # hand-computed: stale by 2 or 3 frames -> 4 or 6 px; frames 0,1 use the init box (0, 2 px)
    expect = [p.cle_px for p in pairs if p.truth.in_view and math.isfinite(p.cle_px)]
    assert len(expect) == 48 and set(expect) <= {0.0, 2.0, 4.0, 6.0}
    assert s["cle_mean_px"] == pytest.approx(sum(expect) / len(expect))
    # frames 50 and 51 still see the output of frame 48, which had no box: no estimate, failures
    assert s["frames"]["without_estimate"] == 2
    assert s["dp20"] == pytest.approx(48 / 50)
    assert s["target_in_view_ratio"] == pytest.approx(50 / 60)
    assert s["lost_events"] == 1  # the 10 out-of-view frames
    assert s["follow_distance_rmse_m"] == pytest.approx(3.0)
    assert s["latency_ms"]["median"] == pytest.approx(2000 / FPS)
    assert s["frames"]["evaluated"] == 60 and s["frames"]["in_view"] == 50


def test_forecasts_beat_stale_boxes(tmp_path):
    truth = _truth(90)
    plain = records_of(_write_log(tmp_path / "a.jsonl", _log_lines(truth, 6, 0.0)))
    pred = records_of(_write_log(tmp_path / "b.jsonl", _log_lines(truth, 6, 0.0, predict=True)))
    a, _ = compute_summary(truth, plain, init_box=truth[0].box, eval_frames=(0, 89), standoff_m=20)
    b, pairs = compute_summary(truth, pred, init_box=truth[0].box, eval_frames=(0, 89), standoff_m=20)
    assert b["cle_mean_px"] < a["cle_mean_px"]
    assert b["frames"]["from_forecast"] > 60
    assert all(p.cle_px == pytest.approx(0.0) for p in pairs if p.source == "forecast")


def test_large_offsets_lower_dp20_and_auc(tmp_path):
    truth = _truth(30)
    recs = records_of(_write_log(tmp_path / "f.jsonl", _log_lines(truth, 1, 30.0)))
    s, _ = compute_summary(truth, recs, init_box=truth[0].box, eval_frames=(3, 29), standoff_m=20)
    assert s["dp20"] == 0.0
    # one frame stale (-2 px) plus the 30 px offset: 28 px shift of a 40 px wide box,
    # IoU = 12/68 = 0.176 -> passes the thresholds 0, 0.05, 0.10, 0.15 only
    assert s["auc"] == pytest.approx(4 / 21)
    assert s["cle_median_px"] == pytest.approx(28.0)


def test_no_evaluation_window_gives_null_metrics():
    s, pairs = compute_summary(_truth(5), [], init_box=None, eval_frames=None, standoff_m=20)
    assert pairs == [] and s["cle_mean_px"] is None and s["dp20"] is None and s["lost_events"] is None


def test_truncated_last_line_is_reported_not_hidden(tmp_path):
    truth = _truth(20)
    lines = _log_lines(truth, 2)
    problems = []
    recs = records_of(_write_log(tmp_path / "f.jsonl", lines, truncate_last=True), problems)
    assert len(recs) == len(lines) - 1
    assert len(problems) == 1 and "truncated" in problems[0] and "f.jsonl" in problems[0]


def test_garbage_in_the_middle_names_file_and_line(tmp_path):
    lines = _log_lines(_truth(10), 2)
    lines[2] = "{not json"
    with pytest.raises(RawFormatError, match=r"f.jsonl:3"):
        records_of(_write_log(tmp_path / "f.jsonl", lines))
    bad = json.loads(lines[0])
    bad["box_xywh"] = [1, 2, 3]
    lines[2] = json.dumps(bad)
    with pytest.raises(RawFormatError, match=r"f.jsonl:3.*4 numbers"):
        records_of(_write_log(tmp_path / "f.jsonl", lines))


def test_truth_round_trip_and_outputs(tmp_path):
    truth = _truth(30, oov=(3,))
    with TruthWriter(tmp_path / "gt.jsonl") as w:
        for t in truth:
            w.write(t)
    back = read_truth(tmp_path / "gt.jsonl")
    assert back == truth
    s, pairs = compute_summary(back, [], init_box=truth[0].box, eval_frames=(0, 29), standoff_m=20)
    p1 = write_json(tmp_path / "s1.json", s)
    p2 = write_json(
        tmp_path / "s2.json",
        compute_summary(back, [], init_box=truth[0].box, eval_frames=(0, 29), standoff_m=20)[0],
    )
    assert p1.read_bytes() == p2.read_bytes()
    assert json.loads(p1.read_text())["cle_mean_px"] == pytest.approx(s["cle_mean_px"])
    assert not math.isnan(s["cle_mean_px"])
    assert plot_cle(pairs, tmp_path / "cle.png").stat().st_size > 1000
    assert plot_trajectories(back, tmp_path / "top.png").stat().st_size > 1000


def test_annotated_video_draws_truth_and_estimate(tmp_path):
    import cv2
    import numpy as np

    from missions.report import annotate_video

    truth = _truth(12)
    raw = tmp_path / "raw.mp4"
    w = cv2.VideoWriter(str(raw), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (320, 240))
    for _ in truth:
        w.write(np.full((240, 320, 3), 60, np.uint8))
    w.release()
    recs = records_of(_write_log(tmp_path / "f.jsonl", _log_lines(truth, 2, 30.0)))
    pairs = pair_frames(truth, recs, truth[0].box)
    out = annotate_video(raw, [t.frame_index for t in truth], pairs, tmp_path / "a.mp4")
    cap = cv2.VideoCapture(str(out))
    assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == 12
    cap.set(cv2.CAP_PROP_POS_FRAMES, 6)
    ok, img = cap.read()
    assert ok
    _b, g, r = (img[..., k].astype(int) for k in range(3))
    assert ((g > 150) & (r < 100)).sum() > 50  # the green ground-truth box
    assert ((r > 150) & (g < 100)).sum() > 50  # the red estimate, 30 px to the right


def test_standalone_forecasts_count_when_made_before_the_next_exposure(tmp_path):
    from pvtpp.records.flightlog import Forecast

    truth = _truth(12)
    recs = records_of(_write_log(tmp_path / "f.jsonl", _log_lines(truth, 3, 6.0)))
    gt5 = truth[5].box
    good = Forecast(5.0, (gt5.x_px + 1.0, gt5.y_px, gt5.w_px, gt5.h_px), 5 / FPS + 0.001)
    late = Forecast(6.0, (0.0, 0.0, 10.0, 10.0), 7 / FPS + 0.001)  # after frame 7's exposure
    untimed = Forecast(7.0, (0.0, 0.0, 10.0, 10.0), math.nan)
    base = {p.frame_index: p for p in pair_frames(truth, recs, truth[0].box)}
    pairs = {p.frame_index: p for p in pair_frames(truth, recs, truth[0].box, [good, late, untimed])}
    assert base[5].source == "raw" and base[5].cle_px == pytest.approx(4.0)  # frame 0 + 6 px, 5 frames old
    assert pairs[5].source == "forecast" and pairs[5].cle_px == pytest.approx(1.0)
    assert pairs[6].source == base[6].source and pairs[6].cle_px == base[6].cle_px  # too late for frame 6
    assert pairs[7].cle_px == base[7].cle_px  # no time: not placed


def test_reacquired_events_count_the_re_acquisitions_in_the_follow_phase(tmp_path):
    truth = _truth(60)
    lines = [json.loads(s) for s in _log_lines(truth, 2, 0.0)]
    for rec in lines:
        if rec["frame_index"] in (10, 12, 30, 58):
            rec["reason"] = "reacquired"
    recs = records_of(_write_log(tmp_path / "f.jsonl", [json.dumps(x) for x in lines]))
    s, _ = compute_summary(truth, recs, init_box=truth[0].box, eval_frames=(11, 40), standoff_m=20.0)
    assert s["reacquired_events"] == 2  # frames 12 and 30; 10 and 58 are outside the follow phase
    s, _ = compute_summary(truth, recs, init_box=truth[0].box, eval_frames=None, standoff_m=20.0)
    assert s["reacquired_events"] is None
