"""The latency-aware loop: newest frame when free, stale frames dropped and counted, exact timestamps."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from companion.pipeline import FixedLatency, TrackingPipeline, resolve_latency
from companion.sources.base import Frame
from pvtpp.clock import VirtualClock
from pvtpp.trackers.base import Tracker
from pvtpp.types import Box, TrackerOutput
from tests.companion.doubles import BlobTracker, ConstantVelocityPredictor, SyntheticCamera


def started_pipeline(tracker: Tracker, latency, box: Box | None = None):
    """A pipeline on a virtual clock and a synthetic camera, started on the camera's first frame
    (on the true box unless ``box`` is given): ``(clock, camera, pipeline)``."""
    clock = VirtualClock()
    cam = SyntheticCamera(clock)
    pipe = TrackingPipeline(tracker, ConstantVelocityPredictor(), clock, latency=latency)
    frames = cam.poll()
    pipe.feed(frames)
    pipe.start(frames[0], cam.true_box(0.0) if box is None else box)
    return clock, cam, pipe


def run_emulated(latency_s: float, seconds: float, dt_s: float = 0.01):
    clock, cam, pipe = started_pipeline(BlobTracker(), FixedLatency(latency_s))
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
    clock, cam, pipe = started_pipeline(BlobTracker(), FixedLatency(0.1))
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


class GatedTracker(Tracker):
    """Works until the test releases it: the test, not the machine's speed, decides how long."""

    name = "test-gated"

    def __init__(self) -> None:
        self.started = threading.Event()
        self.release = threading.Event()
        self.frames: list[int] = []

    def init(self, frame, box):
        self.box = box

    def track(self, frame):
        self.frames.append(int(frame[0, 0, 0]))
        self.started.set()
        if not self.release.wait(10.0):  # a step() that waited for the tracker never releases it
            raise TimeoutError("never released")
        self.release.clear()
        return TrackerOutput(self.box, 0.9)


def test_measured_mode_runs_tracker_in_worker_and_measures_time():
    clock = VirtualClock()
    tracker = GatedTracker()
    pipe = TrackingPipeline(tracker, ConstantVelocityPredictor(), clock, latency=None)

    def frame(i):  # the frame index is painted into the image: the tracker sees which it got
        return Frame(i, clock.now_s(), np.full((48, 64, 3), i, np.uint8))

    pipe.feed([frame(0)])
    pipe.start(pipe.newest_frame, Box(10, 10, 8, 8))
    pipe.feed([frame(1)])
    assert pipe.step(clock.now_s()) == []  # the tracker starts on frame 1 in its worker
    obs = []
    i = 2
    try:
        for _ in range(3):
            assert tracker.started.wait(10.0)
            tracker.started.clear()
            # 30 ms of clock time pass while the tracker works; step() returns at once meanwhile
            for _ in range(3):
                clock.advance_s(0.01)
                pipe.feed([frame(i)])
                i += 1
                assert pipe.step(clock.now_s()) == [] and pipe.in_flight == 1
            tracker.release.set()
            deadline = time.monotonic() + 10.0
            got: list = []
            while not got and time.monotonic() < deadline:  # the worker finishing; no time asserted
                got = pipe.step(clock.now_s())
                time.sleep(0.001)
            obs += got
    finally:
        tracker.release.set()
        pipe.close()
    assert len(obs) == 3 and all(o.valid for o in obs)
    # the newest frame when free (1, then 4 and 7: the frames shown when each result came in)
    assert [o.frame_index for o in obs] == [1, 4, 7] and tracker.frames == [1, 4, 7, 10]
    # start and done times are the clock's: each result took the 30 ms that passed meanwhile
    assert [o.t_start_s for o in obs] == pytest.approx([0.0, 0.03, 0.06], abs=1e-9)
    for o in obs:
        assert o.t_done_s - o.t_start_s == pytest.approx(0.03, abs=1e-9)
    # frames 2, 3, 5, 6, 8, 9 were never processed
    assert pipe.stats.dropped_stale == 6 > len(obs)


class RaisingTracker(Tracker):
    name = "test-raising"

    def init(self, frame, box):
        self.box = box

    def track(self, frame):
        raise RuntimeError("boom")


def test_tracker_exception_is_an_invalid_observation():
    clock, cam, pipe = started_pipeline(RaisingTracker(), FixedLatency(0.02), Box(1, 1, 5, 5))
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
    clock, cam, pipe = started_pipeline(BlobTracker(), resolve_latency("xavier-siamrpn-mobile", seed=1))
    clock.set_s(0.5)
    pipe.feed(cam.poll())
    obs = pipe.step(0.5)
    assert obs and all(o.predictor_latency_s > 0 for o in obs)
    assert all(o.t_done_s - o.t_start_s >= o.predictor_latency_s for o in obs)


class OverlapGuardTracker(GatedTracker):
    """A GatedTracker that records an ``init`` made while a ``track`` is still running (two
    threads inside one tracker object)."""

    def __init__(self) -> None:
        super().__init__()
        self.in_track = threading.Event()
        self.init_during_track = 0

    def init(self, frame, box):
        if self.in_track.is_set():
            self.init_during_track += 1
        super().init(frame, box)

    def track(self, frame):
        self.in_track.set()
        try:
            return super().track(frame)
        finally:
            self.in_track.clear()


def test_measured_mode_restart_waits_for_the_running_job_before_touching_the_tracker():
    clock = VirtualClock()
    tracker = OverlapGuardTracker()
    pipe = TrackingPipeline(tracker, ConstantVelocityPredictor(), clock, latency=None)

    def frame(i):
        return Frame(i, clock.now_s(), np.full((48, 64, 3), i, np.uint8))

    pipe.feed([frame(0)])
    pipe.start(pipe.newest_frame, Box(10, 10, 8, 8))
    pipe.feed([frame(1)])
    pipe.step(clock.now_s())
    try:
        assert tracker.started.wait(10.0)  # the worker is inside track() on frame 1
        # the release comes from another thread: a restart that waits lets the job finish first,
        # one that does not calls init while track() still runs
        threading.Timer(0.05, tracker.release.set).start()
        pipe.feed([frame(2)])
        pipe.start(pipe.newest_frame, Box(12, 12, 8, 8))  # a new track command
        assert tracker.init_during_track == 0 and not tracker.in_track.is_set()
        assert pipe.in_flight == 0 and pipe.stats.processed == 0  # the abandoned job gave nothing
    finally:
        tracker.release.set()
        pipe.close()


def test_a_deferred_emulated_job_runs_after_the_tick_and_gives_the_same_flight():
    """Lockstep defers the tracker to after the tick's answer (companion.tracker_jobs): the job is
    not computed when it starts, it is when run_deferred is called or its result is due, and the
    observations are those of the undeferred pipeline, result for result."""

    def fly(defer: bool, restart_at: int | None = None):
        tracker = BlobTracker()
        clock, cam, pipe = started_pipeline(tracker, FixedLatency(0.045))
        pipe.defer_emulated = defer
        obs, pending_after_step, newest = [], 0, None
        for i in range(60):
            clock.advance_s(0.01)
            frames = cam.poll()
            newest = frames[-1] if frames else newest
            pipe.feed(frames)
            n_before = tracker.n_track
            obs += pipe.step(clock.now_s())
            if defer and pipe.in_flight and tracker.n_track == n_before:
                pending_after_step += 1  # started at this step, not yet computed
            if i == restart_at:  # a restart abandons the job in flight: it is computed first
                pipe.start(newest, pipe.last_valid.box)
            if i % 3 == 0:  # not every step: some jobs are computed when their result is due
                pipe.run_deferred()
        return (
            [(o.frame_index, o.t_done_s, o.box.to_xywh(), o.valid) for o in obs],
            tracker.n_track,
            pending_after_step,
        )

    plain, n_plain, _ = fly(False)
    deferred, n_deferred, pending = fly(True)
    assert deferred == plain and n_deferred == n_plain and len(plain) > 10
    assert pending > 5  # the deferral happened
    assert fly(True, restart_at=31)[:2] == fly(False, restart_at=31)[:2]


def test_deferred_run_computes_once_and_keeps_its_error():
    from companion.tracker_jobs import DeferredRun

    calls = []
    d = DeferredRun(lambda: calls.append(1) or (None, None, "", 0.0))
    assert d.pending and not d.done() and calls == []
    assert d.result() == (None, None, "", 0.0) and calls == [1]
    d.run()
    assert calls == [1] and d.done()
    bad = DeferredRun(lambda: 1 / 0)
    bad.run()
    with pytest.raises(ZeroDivisionError):
        bad.result()

    def interrupted():
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # not kept for later: it stops the companion now
        DeferredRun(interrupted).run()
