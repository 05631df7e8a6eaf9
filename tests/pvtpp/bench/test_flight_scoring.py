"""A flight is scored by the benchmark's pairing rule (``pair_flight`` runs ``pairing.choose``),
and its CLE summary is the benchmark's counting."""

import bisect
import math

import numpy as np
import pytest

from pvtpp.bench.cle import cle_stats
from pvtpp.bench.metrics import precision_curves, success_curves
from pvtpp.bench.pairing import pair, pair_flight
from pvtpp.records.flightlog import FlightRecord, Forecast
from pvtpp.records.raw import RawSequence
from pvtpp.types import Box

FPS = 30.0


def reference(frames, records, init_box, standalone=()):
    """The per-frame loop of the pairing rule (the mission summary's, before it shared the
    benchmark's pairing; with the benchmark's "no newer information" rule for forecasts)."""
    by_done = sorted(records, key=lambda r: (r.t_done_s, r.frame_index))
    done = [r.t_done_s for r in by_done]
    fc = {}
    made_by = [(r.t_done_s, p) for r in records for p in r.forecasts] + [(math.nan, p) for p in standalone]
    for t_done, p in made_by:
        if not math.isfinite(p.target_frame):
            continue
        made = p.t_made_s if math.isfinite(p.t_made_s) else t_done
        if math.isfinite(made):
            fc.setdefault(round(p.target_frame), []).append((made, p.box))
    for v in fc.values():
        v.sort(key=lambda mb: mb[0])
    times = [t for _, t in frames]
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 1 / 30
    out = []
    for j, (f, t) in enumerate(frames):
        deadline = times[j + 1] if j + 1 < len(times) else t + dt
        k = bisect.bisect_left(done, deadline - 1e-9)
        newest_output_s = done[k - 1] if k > 0 else -math.inf
        cands = [(m, b) for m, b in fc.get(f, ()) if m < deadline - 1e-9]
        # a forecast stands only if made no earlier than the newest output known by the deadline
        if cands and cands[-1][1] is not None and cands[-1][0] >= newest_output_s:
            out.append((cands[-1][1], "forecast"))
            continue
        if k > 0:
            box = by_done[k - 1].box
            out.append((box, "raw" if box is not None else "none"))
        else:
            out.append((init_box, "init") if init_box is not None else (None, "none"))
    return out


def random_flight(rng, n_frames=80):
    records, standalone = [], []
    f = int(rng.integers(1, 5))
    while f < n_frames:
        t0 = f / FPS + float(rng.uniform(0, 0.01))
        t1 = t0 + float(rng.choice([0.02, 1 / FPS, 0.05, 0.09]))  # some exactly on an exposure
        box = None if rng.random() < 0.1 else [float(f), 1.0, float(rng.choice([0.0, 10.0])), 10.0]
        preds = tuple(
            Forecast(float(f + k), (100.0 + f + k, 2.0, 10.0, 10.0), t1, f)
            for k in range(int(rng.integers(0, 4)))
        )
        records.append(FlightRecord(f, t0, t0, round(t1, 9), box, 0.9, "ACTIVE", predictions=preds))
        if rng.random() < 0.3:  # a forecast made when a frame arrived, sometimes at a result's time
            tm = t1 if rng.random() < 0.5 else t1 + 0.013
            standalone.append(Forecast(float(f + 2), (200.0 + f, 3.0, 10.0, 10.0), tm, f))
        f += int(rng.integers(1, 4))
    return records, standalone


@pytest.mark.parametrize("seed", range(6))
def test_flight_pairing_equals_the_mission_loop(seed):
    rng = np.random.default_rng(seed)
    records, standalone = random_flight(rng)
    frames = [(i, i / FPS) for i in range(3, 80) if i != 40]  # a frame without ground truth
    for init in (Box(5.0, 5.0, 10.0, 10.0), None):
        got = [(e.box, e.source) for e in pair_flight(frames, records, init, standalone)]
        assert got == reference(frames, records, init, standalone)


def test_a_forecast_without_a_usable_box_leaves_the_frame_to_the_outputs():
    rec = FlightRecord(0, 0.0, 0.0, 0.01, [1.0, 1.0, 10.0, 10.0], 1.0, "ACTIVE")
    fresh = Forecast(1.0, (0.0, 0.0, 0.0, 10.0), 0.02)  # zero width
    older = Forecast(1.0, (7.0, 7.0, 10.0, 10.0), 0.015)
    (e0, e1) = pair_flight([(0, 0.0), (1, 1 / FPS)], [rec], None, [older, fresh])
    assert (e0.source, e1.source) == ("raw", "raw") and e1.box == Box(1.0, 1.0, 10.0, 10.0)
    assert [(e.box, e.source) for e in (e0, e1)] == reference(
        [(0, 0.0), (1, 1 / FPS)], [rec], None, [older, fresh]
    )


def test_a_flight_and_a_bench_run_pair_alike_off_the_boundaries():
    """Outputs away from exposure times: the flight's rule (known before the next exposure, the
    first output's box before it) and the benchmark's σ = 0.99 agree on every frame."""
    frames = [0, 3, 5, 9, 12]
    done = [(f + 0.3) / FPS for f in frames]
    boxes = [[f, 0.0, 10.0, 10.0] for f in frames]
    raw = RawSequence(
        video="v",
        tracker="t",
        fps=FPS,
        frame_index=frames,
        t_start_s=[f / FPS for f in frames],
        t_done_s=done,
        boxes_xywh=boxes,
        scores=[1.0] * 5,
        forecast_target=[7, 8],
        forecast_boxes_xywh=[[70.0, 0, 10, 10], [80.0, 0, 10, 10]],
        forecast_t_made_s=[done[2], done[2]],
        forecast_based_on=[5, 5],
    )
    bench = pair(raw, 16, np.array([0.99]), FPS)[0, :, 0].tolist()
    records = [
        FlightRecord(
            f,
            f / FPS,
            f / FPS,
            t,
            b,
            1.0,
            "ACTIVE",
            predictions=(Forecast(7.0, (70.0, 0, 10, 10), t, f), Forecast(8.0, (80.0, 0, 10, 10), t, f))
            if f == 5
            else (),
        )
        for f, t, b in zip(frames, done, boxes)
    ]
    flight = pair_flight([(i, i / FPS) for i in range(16)], records, Box.from_xywh(boxes[0]))
    assert [e.box.x_px for e in flight] == bench


def test_mission_cle_summary_is_the_benchmarks_counting():
    """cle_stats' DP@20 and AUC are the benchmark's precision (20 px) and success AUC of the
    same per-frame boxes (centres differ by the toolkit's -1/2 px on both sides, not in distance)."""
    rng = np.random.default_rng(3)
    gt = np.column_stack(
        [rng.uniform(50, 300, 40), rng.uniform(50, 300, 40), np.full(40, 30.0), np.full(40, 20.0)]
    )
    est = gt + np.column_stack([rng.normal(0, 15, (40, 2)), rng.normal(0, 3, (40, 2))])
    cle = [Box.from_xywh(e).center_distance_px(Box.from_xywh(g)) for e, g in zip(est, gt)]
    iou = [Box.from_xywh(e).iou(Box.from_xywh(g)) for e, g in zip(est, gt)]
    s = cle_stats(cle, iou)
    assert s.dp20 == pytest.approx(precision_curves(gt, est[None])[0, 20])
    assert s.auc == pytest.approx(success_curves(gt, est[None])[0].mean())
    assert 0.0 < s.dp20 < 1.0 and s.mean_px == pytest.approx(np.mean(cle))
    assert cle_stats([5.0, math.inf], [0.5, 0.0]).dp20 == 0.5  # no estimate: a failure
    assert cle_stats([]).mean_px is None and cle_stats([]).dp20 is None


def test_known_before_the_next_exposure_is_strict():
    """An output done exactly 1 ns before the next exposure is too late for the frame (the
    mission's rule ``t < t_next - 1 ns``); the benchmark's queries are inclusive, so the flight
    passes the float just below."""
    frames = [(0, 0.0), (1, 1 / FPS), (2, 2 / FPS)]
    a = FlightRecord(0, 0.0, 0.0, 0.001, [1.0, 0.0, 10.0, 10.0], 1.0, "ACTIVE")
    b = FlightRecord(1, 0.01, 0.01, 1 / FPS - 1e-9, [2.0, 0.0, 10.0, 10.0], 1.0, "ACTIVE")
    got = [e.box.x_px for e in pair_flight(frames, [a, b], None)]
    assert got == [1.0, 2.0, 2.0]
    assert got == [box.x_px for box, _ in reference(frames, [a, b], None)]
