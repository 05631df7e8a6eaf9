import numpy as np
import pytest

from pvtpp.bench.metrics import (
    PRECISION_THRESHOLDS,
    SUCCESS_THRESHOLDS,
    centers,
    iou_xywh,
    precision_curves,
    success_curves,
)
from pvtpp.bench.pairing import default_sigmas, pair, pair_loop, parse_sigmas
from pvtpp.records.raw import RawFormatError, RawSequence

FPS = 30.0


def raw_of(frames, done_s, boxes=None, **kw):
    n = len(frames)
    boxes = boxes if boxes is not None else [[f, 0, 10, 10] for f in frames]  # x encodes the frame
    return RawSequence(
        video="v",
        tracker="t",
        fps=FPS,
        frame_index=frames,
        t_start_s=[0.0] * n,
        t_done_s=done_s,
        boxes_xywh=boxes,
        scores=[1.0] * n,
        **kw,
    )


def chosen(raw, n, sigmas):
    return pair(raw, n, np.asarray(sigmas, float), FPS)[:, :, 0].astype(int).tolist()


def test_sigmas_are_the_official_51_values():
    s = default_sigmas()
    assert s.size == 51 and s[0] == 0.0 and s[-1] == pytest.approx(1.0)
    assert np.array_equal(s, np.arange(0.0, 1.0 + 0.01, 0.02))
    assert parse_sigmas("0,0.5,1").tolist() == [0, 0.5, 1]
    assert np.array_equal(parse_sigmas("0:1:0.02"), s)
    with pytest.raises(ValueError, match="--sigmas"):
        parse_sigmas("a:b")


def test_realtime_tracker_lags_one_frame_at_sigma0_and_not_near_1():
    # every frame processed, each done 20 ms after it is shown
    n = 6
    raw = raw_of(list(range(n)), [f / FPS + 0.02 for f in range(n)])
    at0, at_half, at_07, at_098 = chosen(raw, n, [0.0, 0.5, 0.7, 0.98])
    assert at0 == [0, 0, 1, 2, 3, 4]  # frame i gets frame i-1's output (frame 0: init box)
    assert at_half == [0, 0, 1, 2, 3, 4]  # 20 ms is 0.6 frame: still late at σ = 0.5
    assert at_07 == [0, 1, 2, 3, 4, 5]
    assert at_098 == [0, 1, 2, 3, 4, 5]


def test_sigma_threshold_is_inclusive_and_strictly_latency_based():
    n = 4
    # output for frame f done exactly at (f + 0.5) / fps
    raw = raw_of(list(range(n)), [(f + 0.5) / FPS for f in range(n)])
    below, at, above = chosen(raw, n, [0.48, 0.5, 0.52])
    assert below == [0, 0, 1, 2]
    assert at == [0, 1, 2, 3]  # timestamp <= (i + σ) / fps
    assert above == [0, 1, 2, 3]


def test_slow_tracker_skips_frames_and_init_box_fills_the_start():
    # init done at 100 ms (3 frames), then frames 3 and 7 processed, each ~120 ms
    raw = raw_of([0, 3, 7], [0.1, 0.22, 0.35])
    at0 = chosen(raw, 12, [0.0])[0]
    # timestamps[0] counts as 0 -> frames 0..6 (t < 0.22) get the init box; 0.22 <= 7/30
    assert at0 == [0, 0, 0, 0, 0, 0, 0, 3, 3, 3, 3, 7]
    assert set(at0) == {0, 3, 7}


def test_forecasts_win_when_available_in_time_at_every_sigma():
    raw = raw_of(
        [0, 2],
        [0.01, 0.1],
        forecast_target=[3, 3, 4],
        forecast_boxes_xywh=[[30, 0, 10, 10], [31, 0, 10, 10], [40, 0, 10, 10]],
        forecast_t_made_s=[0.095, 0.11, 0.15],
        forecast_based_on=[2, 2, 2],
    )
    at0, at1 = chosen(raw, 6, [0.0, 1.0])
    # frame 3 at σ=0: query 0.1 -> the forecast made at 0.095 (box 30) is older than the output of
    # frame 2 done at 0.1: that output is newer information and stands; at σ=1: query 0.133 -> the
    # forecast made at 0.11 (box 31), after that output. Frame 4: forecast at 0.15 misses
    # 4/30=0.133 but meets 5/30.
    assert at0 == [0, 0, 0, 2, 2, 2]
    assert at1 == [0, 0, 2, 31, 40, 2]
    assert chosen(raw, 6, [0.0])[0] == at0
    no_fc = pair(raw, 6, np.array([0.0]), FPS, use_forecasts=False)[0, :, 0].astype(int).tolist()
    assert no_fc == [0, 0, 0, 2, 2, 2]


def test_a_forecast_stands_only_where_no_newer_information_is_available():
    # Hand-worked: outputs of frames 0 (init), 1 done at 1.4/30, 2 done at 2.4/30 (under a frame);
    # after the output of 1 the predictor forecast frame 2 (made at 1.5/30, box 20), after the
    # output of 2 frame 3 (made at 2.5/30, box 30).
    raw = raw_of(
        [0, 1, 2],
        [0.0, 1.4 / FPS, 2.4 / FPS],
        forecast_target=[2, 3],
        forecast_boxes_xywh=[[20, 0, 10, 10], [30, 0, 10, 10]],
        forecast_t_made_s=[1.5 / FPS, 2.5 / FPS],
        forecast_based_on=[1, 2],
    )
    at0, at_half, at1 = chosen(raw, 4, [0.0, 0.5, 1.0])
    # σ = 0: frames 2 and 3 (queries 2/30, 3/30) get their forecasts, made after the newest output
    assert at0 == [0, 0, 20, 30]
    # σ = 0.5: frame 2 (query 2.5/30): the tracker's own output for frame 2 (done 2.4/30) is newer
    # than the forecast made at 1.5/30: it stands. Frame 1 (query 1.5/30): its own output. Frame 3:
    # no output newer than its forecast: the forecast stands.
    assert at_half == [0, 1, 2, 30]
    assert at1 == [0, 1, 2, 30]
    assert np.array_equal(
        pair(raw, 4, np.array([0.0, 0.5, 1.0]), FPS), pair_loop(raw, 4, np.array([0.0, 0.5, 1.0]), FPS)
    )
    # official update_pred: a forecast made exactly at the query time does not count (strict <)
    exact = raw_of(
        [0, 1],
        [0.0, 0.5 / FPS],
        forecast_target=[2],
        forecast_boxes_xywh=[[20, 0, 10, 10]],
        forecast_t_made_s=[2.0 / FPS],
        forecast_based_on=[1],
    )
    assert chosen(exact, 3, [0.0])[0] == [0, 1, 1]
    assert pair_loop(exact, 3, np.array([0.0]), FPS)[0, :, 0].astype(int).tolist() == [0, 1, 1]


def test_vectorised_pairing_equals_the_loop_on_random_runs():
    rng = np.random.default_rng(5)
    for _ in range(5):
        n = 200
        frames = np.unique(np.concatenate([[0], rng.integers(1, n, 60)]))
        done = np.sort(frames / FPS + rng.uniform(0.01, 0.2, frames.size))
        k = 80
        raw = raw_of(
            frames.tolist(),
            done.tolist(),
            boxes=rng.uniform(1, 50, (frames.size, 4)).tolist(),
            forecast_target=rng.integers(0, n + 5, k),
            forecast_boxes_xywh=rng.uniform(1, 50, (k, 4)),
            forecast_t_made_s=rng.uniform(0, n / FPS, k),
            forecast_based_on=np.zeros(k, int),
        )
        sig = default_sigmas()
        assert np.array_equal(pair(raw, n, sig, FPS), pair_loop(raw, n, sig, FPS))


def test_results_beyond_the_video_are_an_error():
    raw = raw_of([0, 5], [0.0, 0.2])
    with pytest.raises(RawFormatError, match="row 1: frame index 5 is beyond the video's 4"):
        pair(raw, 4, default_sigmas(), FPS)


# ------------------------------------------------------------------ metrics ---------------
def test_success_hand_computed():
    gt = np.array([[1, 1, 10, 10], [1, 1, 10, 10], [1, 1, 10, 10], [5, 5, 10, 10]], float)
    pred = np.array([[[1, 1, 10, 10], [6, 1, 10, 10], [20, 20, 5, 5], [5, 5, 10, 10]]], float)
    # IoUs: 1, 50/150 = 1/3, 0, 1
    s = success_curves(gt, pred)[0]
    assert s.shape == (21,)
    assert s[0] == 0.75  # IoU > 0: three frames
    assert s[6] == 0.75  # > 0.30
    assert s[7] == 0.5  # > 0.35: only the two perfect frames
    assert s[20] == 0.0  # IoU 1 is not > 1.0
    assert s.mean() == pytest.approx((0.75 * 7 + 0.5 * 13) / 21)


def test_invalid_ground_truth_counts_as_success_failure_and_precision_hit():
    # frame 1 NaN, frame 2 zero width, frame 3 x = 0 (a GT value <= 0: invalid for success),
    # frame 4 negative corner
    gt = np.array([[1, 1, 10, 10], [np.nan] * 4, [5, 5, 0, 10], [0, 5, 10, 10], [-30, -30, 10, 10]], float)
    pred = np.array([[[1, 1, 10, 10], *[[100, 100, 10, 10]] * 3, [-30, -30, 10, 10]]], float)
    s = success_curves(gt, pred)[0]
    # only frame 0 succeeds: frame 4 is a perfect match but its GT is invalid -> IoU -1
    assert s[0] == pytest.approx(1 / 5)
    p = precision_curves(gt, pred)[0]
    # frame 0 within 0 px; NaN and negative-centre GT frames get distance -1 -> within every threshold.
    # Frame 2's centre (4.5, 9.5) and frame 3's (4.5, 9.5) are positive: real distances, misses.
    assert p[0] == pytest.approx(3 / 5) and p[-1] == pytest.approx(3 / 5)
    strict = precision_curves(gt, pred, strict=True)[0]
    assert strict[0] == pytest.approx(1 / 5) and strict[-1] == pytest.approx(1 / 5)


def test_precision_centres_and_thresholds():
    assert centers(np.array([[10.0, 20.0, 5.0, 7.0]])).tolist() == [[12.0, 23.0]]
    gt = np.array([[10, 10, 10, 10]] * 4, float)
    pred = np.array([[[10, 10, 10, 10], [13, 14, 10, 10], [30, 10, 10, 10], [30.5, 10, 10, 10]]])
    p = precision_curves(gt, pred)[0]  # distances 0, 5, 20, 20.5
    assert p[0] == 0.25 and p[4] == 0.25 and p[5] == 0.5 and p[20] == 0.75 and p[21] == 1.0


def test_absent_frames_removed_but_denominator_kept():
    gt = np.array([[1, 1, 10, 10]] * 4, float)
    pred = np.array([[[1, 1, 10, 10], [50, 50, 10, 10], [1, 1, 10, 10], [1, 1, 10, 10]]])
    vis = np.array([True, False, True, False])
    assert success_curves(gt, pred, vis)[0][0] == 0.5  # 2 visible successes / 4 frames
    assert precision_curves(gt, pred, vis)[0][0] == 0.5


def _toolkit_success(gt, res):  # the toolkit's loop, restated
    n = len(gt)
    iou = -np.ones(n)
    m = np.sum(gt > 0, axis=1) == 4
    iou[m] = iou_xywh(gt[m], res[m])
    return np.array([np.sum(iou > t) / n for t in SUCCESS_THRESHOLDS])


def _toolkit_precision(gt, res):
    n = len(gt)
    gc, rc = centers(gt), centers(res)
    d = -np.ones(n)
    m = np.sum(gc > 0, axis=1) == 2
    d[m] = np.sqrt(np.sum((gc[m] - rc[m]) ** 2, axis=1))
    return np.array([np.sum(d <= t) / n for t in PRECISION_THRESHOLDS])


def test_vectorised_metrics_equal_the_toolkit_loop():
    rng = np.random.default_rng(0)
    gt = rng.uniform(-5, 60, (300, 4))
    gt[::17] = np.nan
    pred = gt[None] + rng.normal(0, 6, (4, 300, 4))
    pred[..., 2:] = np.abs(pred[..., 2:])
    s, p = success_curves(gt, pred), precision_curves(gt, pred)
    for k in range(4):
        assert np.array_equal(s[k], _toolkit_success(gt, pred[k]))
        assert np.array_equal(p[k], _toolkit_precision(gt, pred[k]))


def _random_raw(rng, n, k=80):
    frames = np.unique(np.concatenate([[0], rng.integers(1, n, 60)]))
    # some outputs exactly on query times (ties), the rest anywhere
    done = frames / FPS + rng.choice([0.01, 0.5 / FPS, 1 / FPS], frames.size)
    done = np.maximum.accumulate(done + rng.uniform(0, 0.05, frames.size) * (rng.random(frames.size) < 0.5))
    return raw_of(
        frames.tolist(),
        done.tolist(),
        boxes=rng.uniform(1, 50, (frames.size, 4)).tolist(),
        forecast_target=rng.integers(0, n + 5, k),
        forecast_boxes_xywh=rng.uniform(1, 50, (k, 4)),
        forecast_t_made_s=np.where(
            rng.random(k) < 0.3, rng.integers(0, n, k) / FPS, rng.uniform(0, n / FPS, k)
        ),
        forecast_based_on=np.zeros(k, int),
    )


@pytest.mark.parametrize("sigmas", [None, [0.5, 0.0, 1.0, 0.25], [0.0, 0.7, 1.9, 3.0], [0.3]])
def test_change_point_pairing_equals_the_loop_for_any_sigma_list(sigmas):
    rng = np.random.default_rng(11)
    sig = default_sigmas() if sigmas is None else np.array(sigmas)
    for _ in range(4):
        raw = _random_raw(rng, 150)
        assert np.array_equal(pair(raw, 150, sig, FPS), pair_loop(raw, 150, sig, FPS))
        assert np.array_equal(
            pair(raw, 150, sig, FPS, use_forecasts=False), pair_loop(raw, 150, sig, FPS, use_forecasts=False)
        )


def test_batched_curves_equal_direct_metrics_with_invalid_gt_and_absent_frames():
    from pvtpp.bench.metrics import batch_curves
    from pvtpp.bench.pairing import pair_changes

    rng = np.random.default_rng(3)
    sig = default_sigmas()
    items, expected = [], []
    for q in range(3):
        n = 120 + 10 * q
        gt = rng.uniform(1, 50, (n, 4))
        gt[::9] = np.nan
        gt[4::13, 1] = -2.0
        vis = rng.random(n) > 0.2 if q != 1 else None
        raw = _random_raw(rng, n)
        pr = pair_changes(raw, n, sig, FPS)
        items.append((gt, pr, vis))
        expected.append((pr.chosen_boxes(), gt, vis))
    for strict in (False, True):
        got = batch_curves(items, strict)
        for (s, p), (boxes, gt, vis) in zip(got, expected):
            assert np.array_equal(s, success_curves(gt, boxes, vis))
            assert np.array_equal(p, precision_curves(gt, boxes, vis, strict))
