import dataclasses
from collections.abc import Sequence as Seq

import numpy as np
import pytest

from pvtpp.bench.latency import LatencyProfile, LatencySpec, profile_from_runtime, resolve_profile
from pvtpp.bench.runner import EmulatedTiming, MeasuredTiming, OnlineRunner, RunConfig, tracker_factory_for
from pvtpp.clock import VirtualClock
from pvtpp.data.base import Sequence
from pvtpp.data.synthetic import make_synthetic
from pvtpp.predictors.base import Predictor
from pvtpp.trackers.gt_noise import GtNoiseConfig
from pvtpp.types import Box, Prediction, PredictionSource, TrackResult

EXACT = GtNoiseConfig(center_noise=0, size_noise=0, drift=0)


class ConstantVelocity(Predictor):
    """Tiny test predictor: extrapolates the last two tracker outputs linearly in frame index."""

    name = "test-cv"

    def reset(self, init_box, frame_index=0, image_size_px=None):
        self.hist = [(frame_index, np.array(init_box.to_xywh()))]

    def update(self, result: TrackResult, features=None):
        self.hist.append((result.frame_index, np.array(result.box.to_xywh())))
        self.hist = self.hist[-2:]

    def predict(self, target_frames: Seq[float]) -> list[Prediction]:
        (f0, b0), (f1, b1) = self.hist if len(self.hist) == 2 else (self.hist[0], self.hist[0])
        v = (b1 - b0) / (f1 - f0) if f1 != f0 else np.zeros(4)
        return [
            Prediction(t, Box.from_xywh(b1 + v * (t - f1)), PredictionSource.PREDICTOR, f1)
            for t in target_frames
        ]


def seq(n=30):
    gt = np.array([[10.0 + 3 * i, 20.0 + i, 30.0, 40.0] for i in range(n)])
    return Sequence("lin", gt)


def fixed(track_ms, init_ms=None, pred_ms=0.0):
    return LatencyProfile(
        id="t",
        init=None if init_ms is None else LatencySpec.fixed(init_ms),
        track=LatencySpec.fixed(track_ms),
        predictor=LatencySpec.fixed(pred_ms),
    )


def run(profile, s=None, predictor=None, seed=0):
    r = OnlineRunner(
        tracker_factory_for("gt-noise", EXACT), EmulatedTiming(profile), predictor, RunConfig(seed=seed)
    )
    return r.run_sequence(s or seq())


def test_fast_tracker_processes_every_frame_and_does_not_hang():
    raw = run(fixed(10.0))
    assert raw.frame_index.tolist() == list(range(30))
    # frame f starts when shown, ends 10 ms later
    assert np.allclose(raw.t_start_s, np.arange(30) / 30, atol=1e-9)
    assert np.allclose(raw.t_done_s, np.arange(30) / 30 + 0.01, atol=1e-9)
    assert np.allclose(raw.boxes_xywh, seq().gt_xywh)


def test_slow_tracker_takes_the_newest_frame_and_skips():
    raw = run(fixed(100.0))  # 3 frame intervals per call
    assert raw.frame_index.tolist() == [0, 3, 6, 9, 12, 15, 18, 21, 24, 27]
    raw = run(fixed(50.0, init_ms=120.0))
    # init done at 120 ms -> frame 3 (3.6 frames); then +50 ms each: 170 -> 5, 220 -> 6, 270 -> 8 ...
    assert raw.frame_index.tolist()[:5] == [0, 3, 5, 6, 8]
    assert raw.t_done_s[1] == pytest.approx(0.17)


def test_emulated_runs_are_reproducible_and_seeded():
    prof = resolve_profile("xavier-siammask")
    s = make_synthetic(n_sequences=1, n_frames=90).sequences[0]
    a, b, c = run(prof, s, seed=1), run(prof, s, seed=1), run(prof, s, seed=2)
    assert np.array_equal(a.t_done_s, b.t_done_s) and np.array_equal(a.boxes_xywh, b.boxes_xywh)
    assert not np.array_equal(a.t_done_s, c.t_done_s)
    gaps = np.diff(a.frame_index)
    assert gaps.min() >= 2 and gaps.max() <= 3  # ~71 ms per frame = ~2.1 frame intervals


def test_trace_profile_replays_recorded_runtimes():
    prof = profile_from_runtime([0.02, 0.05, 0.01, 0.09])
    raw = run(prof, seq(12))
    assert np.allclose(raw.runtime_s[:5], [0.02, 0.05, 0.01, 0.09, 0.05])


def test_predictor_time_is_on_the_timeline_and_forecasts_are_stamped():
    without = run(fixed(20.0))
    with_pred = run(fixed(20.0, pred_ms=25.0), predictor=lambda fps: ConstantVelocity(fps))
    # 20 ms alone fits a frame; 20 + 25 ms does not: frames get skipped
    assert without.n_results == 30
    assert with_pred.n_results < 25
    assert with_pred.has_forecasts
    # forecasts are made 25 ms after the output they extrapolate
    done = dict(zip(with_pred.frame_index.tolist(), with_pred.t_done_s.tolist()))
    for based, made in zip(with_pred.forecast_based_on.tolist(), with_pred.forecast_t_made_s.tolist()):
        assert made == pytest.approx(done[based] + 0.025)
    assert np.all(with_pred.forecast_target > with_pred.forecast_based_on)
    # constant velocity on a linear trajectory: every forecast is exact
    gt = seq().gt_xywh
    assert np.allclose(with_pred.forecast_boxes_xywh, gt[with_pred.forecast_target])


class TickingClock(VirtualClock):
    """Measured time without the machine's load in it: every read of the clock takes 50 µs (the
    compute between two reads), and waiting jumps to the instant waited for."""

    def now_ns(self) -> int:
        return self.advance_ns(50_000)

    def wait_until(self, t_s: float, timeout_s: float | None = None) -> bool:
        target_ns = round(t_s * 1e9)
        if target_ns > super().now_ns():
            self.set_ns(target_ns)
        return True


def test_measured_mode_with_a_clock_and_a_tracker_faster_than_the_frames():
    s = seq(12)
    r = OnlineRunner(
        tracker_factory_for("gt-noise", EXACT), MeasuredTiming(TickingClock), None, RunConfig(fps=200.0)
    )
    raw = r.run_sequence(s)
    assert raw.frame_index.tolist() == list(range(12))  # ~50 µs per call: every frame, no hang
    assert np.all(raw.t_start_s[1:] >= np.arange(1, 12) / 200.0 - 1e-9)  # never before the frame is shown
    assert np.all(raw.t_done_s > raw.t_start_s)  # the call's time is measured on the clock
    # the tracker waited for each frame: it starts within a read or two of the frame being shown
    assert np.all(raw.t_start_s[1:] < np.arange(1, 12) / 200.0 + 200e-6)


def test_sequence_without_images_needs_an_oracle_tracker():
    from pvtpp.trackers.base import Tracker

    class Blind(Tracker):
        def init(self, frame, box):
            pass

        def track(self, frame):
            raise AssertionError

    r = OnlineRunner(lambda s, seed: Blind(), EmulatedTiming(fixed(10.0)))
    with pytest.raises(ValueError, match="has no images"):
        r.run_sequence(seq())


def test_tracker_fallbacks_of_a_predictor_are_not_stored_as_forecasts():
    class Fallback(ConstantVelocity):
        def predict(self, target_frames):
            return [
                Prediction(t, Box.from_xywh(self.hist[-1][1]), PredictionSource.TRACKER, self.hist[-1][0])
                for t in target_frames
            ]

    raw = run(fixed(50.0, pred_ms=5.0), predictor=lambda fps: Fallback(fps))
    assert not raw.has_forecasts
    assert raw.meta["n_predictor_fallbacks"] > 0


def test_registered_kalman_predictor_runs_in_the_loop():
    from pvtpp.bench.runner import predictor_factory_for

    raw = run(fixed(50.0, pred_ms=3.0), predictor=predictor_factory_for("kf"))
    assert raw.has_forecasts
    gt = seq().gt_xywh
    # on a constant-velocity trajectory the KF's forecasts converge to the truth
    late = raw.forecast_based_on > 15
    err = np.abs(raw.forecast_boxes_xywh[late] - gt[raw.forecast_target[late]]).max()
    assert err < 3.0


def test_unusable_tracker_outputs_keep_the_previous_box_and_are_counted(caplog):
    from pvtpp.trackers.base import Tracker
    from pvtpp.types import TrackerOutput

    class Flaky(Tracker):
        def init(self, frame, box):
            self.k = 0

        def track(self, frame):
            self.k += 1
            if self.k == 2:
                return TrackerOutput(Box(float("nan"), 0, 5, 5), 0.5)
            return TrackerOutput(Box(self.k, 0, 5, 5), 1.0)

    s = make_synthetic(n_sequences=1, n_frames=8).sequences[0]
    raw = OnlineRunner(lambda seq, seed: Flaky(), EmulatedTiming(fixed(10.0))).run_sequence(s)
    assert raw.boxes_xywh[2].tolist() == raw.boxes_xywh[1].tolist() and raw.scores[2] == 0.0
    assert raw.meta["n_invalid_outputs"] == 1
    assert "not finite boxes" in caplog.text


def test_pvt_dual_kf_recentres_the_search_of_a_tracker_that_accepts_it():
    """The pre-forecaster's box for the frame about to be tracked reaches set_search_centre."""
    from pvtpp.bench.runner import predictor_factory_for
    from pvtpp.trackers.base import Tracker
    from pvtpp.types import TrackerOutput

    s = seq(40)  # constant velocity: 3 px/frame right, 1 down
    gt = s.gt_xywh

    class Hinted(Tracker):
        accepts_search_centre = True
        needs_frame_index = True

        def init(self, frame, box):
            self.hints, self.f = [], 0

        def set_frame_index(self, f):
            self.f = f

        def set_search_centre(self, cx, cy):
            self.hints.append((self.f, cx, cy))

        def track(self, frame):
            return TrackerOutput(Box.from_xywh(gt[self.f]), 1.0)

    made = []

    def factory(seq, seed):
        made.append(Hinted())
        return made[-1]

    OnlineRunner(factory, EmulatedTiming(fixed(50.0)), predictor_factory_for("pvt-dual-kf")).run_sequence(s)
    hints = made[0].hints
    assert len(hints) > 15
    # after a few updates the constant-velocity pre-forecast lands on the true centre of that frame,
    # where the last box's centre (the search centre without a hint) is 2-3 frames behind
    late = [(f, cx, cy) for f, cx, cy in hints if f > 15]
    err = [np.hypot(cx - (gt[f, 0] + gt[f, 2] / 2), cy - (gt[f, 1] + gt[f, 3] / 2)) for f, cx, cy in late]
    assert max(err) < 0.5, err
    made.clear()
    OnlineRunner(factory, EmulatedTiming(fixed(50.0)), predictor_factory_for("kf")).run_sequence(s)
    assert made[0].hints == []  # the plain KF gives no pre-forecast


def test_with_a_tracker_under_half_a_frame_its_own_outputs_beat_stale_forecasts_at_larger_sigma():
    # the `pvtpp bench demo` symptom: at 10 ms per frame the tracker's output for frame i is there
    # by (i + 0.5) / 30, so at σ = 0.5 and 1 the pairing is the tracker's own (the forecasts made
    # for i before it are stale); at σ = 0 the forecasts stand
    from pvtpp.bench.pairing import pair

    class Off(ConstantVelocity):  # forecasts 5 px off the (exact) tracker's outputs
        def predict(self, target_frames):
            return [
                dataclasses.replace(p, box=Box(p.box.x_px + 5, p.box.y_px, p.box.w_px, p.box.h_px))
                for p in super().predict(target_frames)
            ]

    raw = run(fixed(10.0), predictor=Off)
    n = 30  # frames of seq()
    assert raw.forecast_target.size > 0
    sig = np.array([0.0, 0.5, 1.0])
    with_fc = pair(raw, n, sig, 30.0)
    without = pair(raw, n, sig, 30.0, use_forecasts=False)
    assert np.array_equal(with_fc[1:], without[1:])
    assert not np.array_equal(with_fc[0], without[0])
    # a tracker slower than a frame: its outputs differ between σ = 0.5 and 1, and so do the pairings
    slow = run(fixed(45.0), predictor=Off)
    both = pair(slow, 30, sig[1:], 30.0)
    assert not np.array_equal(both[0], both[1])
