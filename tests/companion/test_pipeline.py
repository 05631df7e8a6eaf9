"""The latency-aware loop: newest frame when free, stale frames dropped and counted, exact timestamps."""

from __future__ import annotations

import time

import numpy as np
import pytest

from companion.pipeline import FixedLatency, TrackingPipeline, resolve_latency
from companion.sources.base import Frame
from pvtpp.clock import MonotonicClock, VirtualClock
from pvtpp.trackers.base import Tracker
from pvtpp.types import Box, TrackerOutput
from tests.companion.doubles import BlobTracker, ConstantVelocityPredictor, SyntheticCamera


def run_emulated(latency_s: float, seconds: float, dt_s: float = 0.01):
    clock = VirtualClock()
    cam = SyntheticCamera(clock)
    pipe = TrackingPipeline(
        BlobTracker(), ConstantVelocityPredictor(), clock, latency=FixedLatency(latency_s)
    )
    frames = cam.poll()
    pipe.feed(frames)
    pipe.start(frames[0], cam.true_box(0.0))
    obs = []
    for _ in range(round(seconds / dt_s)):
        clock.advance_s(dt_s)
        pipe.feed(cam.poll())
        obs += pipe.step(clock.now_s())
    return pipe, obs


def test_newest_frame_when_free_and_stale_frames_counted():
    pipe, obs = run_emulated(0.045, 0.3)
    # frame f at f/30 s; 45 ms per frame: 1 (33.3 -> 78.3), 2 (78.3 -> 123.3), 3 (123.3 -> 168.3),
    # then frames 4 and 5 are both captured by 168.3 ms: 5 is taken, 4 is dropped as stale
    assert [o.frame_index for o in obs[:5]] == [1, 2, 3, 5, 6]
    assert obs[0].t_start_s == pytest.approx(1 / 30) and obs[0].t_done_s == pytest.approx(1 / 30 + 0.045)
    assert obs[1].t_start_s == pytest.approx(1 / 30 + 0.045)
    assert obs[3].t_start_s == pytest.approx(1 / 30 + 3 * 0.045)
    for o in obs:
        assert o.t_capture_s <= o.t_start_s < o.t_done_s
        assert o.t_done_s - o.t_start_s == pytest.approx(0.045)
    assert pipe.stats.dropped_stale >= 1
    assert pipe.stats.processed == len(obs)
    # every frame after the init frame is processed, dropped, in flight or waiting: none silently lost
    accounted = pipe.stats.processed + pipe.stats.dropped_stale + pipe.in_flight + pipe.waiting
    assert accounted == pipe.stats.frames_in - 1


def test_results_are_available_only_after_the_emulated_latency():
    clock = VirtualClock()
    cam = SyntheticCamera(clock)
    pipe = TrackingPipeline(BlobTracker(), ConstantVelocityPredictor(), clock, latency=FixedLatency(0.1))
    f0 = cam.poll()
    pipe.feed(f0)
    pipe.start(f0[0], cam.true_box(0.0))
    clock.set_s(0.05)
    pipe.feed(cam.poll())
    assert pipe.step(0.05) == []  # frame 1 started at 33.3 ms, done at 133.3 ms
    clock.set_s(0.13)
    assert pipe.step(0.13) == []
    clock.set_s(0.14)
    pipe.feed(cam.poll())
    (o,) = pipe.step(0.14)
    assert o.frame_index == 1 and o.t_done_s == pytest.approx(1 / 30 + 0.1)


def test_emulated_runs_are_deterministic():
    _, a = run_emulated(0.045, 1.0)
    _, b = run_emulated(0.045, 1.0)
    assert [(o.frame_index, o.t_done_s, o.box.to_xywh()) for o in a] == [
        (o.frame_index, o.t_done_s, o.box.to_xywh()) for o in b
    ]


def test_prediction_compensates_latency():
    pipe, obs = run_emulated(0.1, 1.0)
    t = 1.0
    cam_box = SyntheticCamera(VirtualClock()).true_box(t)
    raw = obs[-1].box  # the latest result is ~100-130 ms old: the target moved ~6-8 px
    pred = pipe.predict_at(t).box
    assert abs(raw.cx_px - cam_box.cx_px) > 4.0
    assert abs(pred.cx_px - cam_box.cx_px) < 1.5


class SlowTracker(Tracker):
    name = "test-slow"

    def init(self, frame, box):
        self.box = box

    def track(self, frame):
        time.sleep(0.03)
        return TrackerOutput(self.box, 0.9)


def test_measured_mode_runs_tracker_in_worker_and_measures_time():
    clock = MonotonicClock()
    pipe = TrackingPipeline(SlowTracker(), ConstantVelocityPredictor(), clock, latency=None)
    img = np.zeros((48, 64, 3), np.uint8)
    pipe.feed([Frame(0, clock.now_s(), img)])
    pipe.start(pipe.newest_frame, Box(10, 10, 8, 8))
    obs = []
    i = 1
    t_end = clock.now_s() + 0.5
    step_s = 0.0
    while clock.now_s() < t_end:
        pipe.feed([Frame(i, clock.now_s(), img)])
        i += 1
        t0 = time.perf_counter()
        obs += pipe.step(clock.now_s())
        step_s += time.perf_counter() - t0
        time.sleep(0.005)
    pipe.close()
    assert 3 <= len(obs) <= 17
    # a loop that waited for the tracker would spend >= 30 ms per result inside step()
    assert step_s < 0.3 * 0.03 * len(obs), f"step() took {step_s:.3f} s in all: it blocked on the tracker"
    for o in obs:
        assert o.t_done_s - o.t_start_s >= 0.029
    assert pipe.stats.dropped_stale > len(obs)


class RaisingTracker(SlowTracker):
    def track(self, frame):
        raise RuntimeError("boom")


def test_tracker_exception_is_an_invalid_observation():
    clock = VirtualClock()
    cam = SyntheticCamera(clock)
    pipe = TrackingPipeline(RaisingTracker(), ConstantVelocityPredictor(), clock, latency=FixedLatency(0.02))
    f = cam.poll()
    pipe.feed(f)
    pipe.start(f[0], Box(1, 1, 5, 5))
    clock.set_s(0.2)
    pipe.feed(cam.poll())
    obs = pipe.step(0.2)
    assert obs and all(not o.valid and o.reason == "tracker_error: RuntimeError" for o in obs)


def test_resolve_latency():
    assert resolve_latency("measured") is None
    assert resolve_latency("45ms").sample_s(3) == pytest.approx(0.045)
    assert resolve_latency("fixed:12.5").sample_s(0) == pytest.approx(0.0125)
    assert resolve_latency(" fixed:12.5 ") == resolve_latency("12.5ms") == FixedLatency(0.0125)
    with pytest.raises(KeyError, match="no-such-profile"):
        resolve_latency("no-such-profile")


def test_bench_profiles_are_seeded_and_add_the_predictor_cost():
    a = resolve_latency("xavier-siamrpn-mobile", seed=3)
    b = resolve_latency("xavier-siamrpn-mobile", seed=3)
    c = resolve_latency("xavier-siamrpn-mobile", seed=4)
    xs = [a.sample_s(i) for i in range(20)]
    assert xs == [b.sample_s(i) for i in range(20)]
    assert xs != [c.sample_s(i) for i in range(20)]
    assert 0.03 < float(np.median(xs)) < 0.06
    clock = VirtualClock()
    cam = SyntheticCamera(clock)
    lat = resolve_latency("xavier-siamrpn-mobile", seed=1)
    pipe = TrackingPipeline(BlobTracker(), ConstantVelocityPredictor(), clock, latency=lat)
    f = cam.poll()
    pipe.feed(f)
    pipe.start(f[0], cam.true_box(0.0))
    clock.set_s(0.5)
    pipe.feed(cam.poll())
    obs = pipe.step(0.5)
    assert obs and all(o.predictor_latency_s > 0 for o in obs)
    assert all(o.t_done_s - o.t_start_s >= o.predictor_latency_s for o in obs)
