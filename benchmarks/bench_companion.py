"""Companion benchmark: per-frame pipeline overhead and setpoint stream timing.

1. Overhead: frame payload decode -> validation -> latest-frame scheduler -> predictor query ->
   gimbal + follow control -> limits -> MAVLink send (real UDP loopback) -> flight-log line, per
   frame, with the tracker's and predictor's own compute time subtracted (both are tiny here).
2. Setpoint stream: the real-time loop on the wall clock at 20 Hz, with a fast tracker and with a
   40 ms tracker in the worker thread; a pymavlink receiver timestamps every
   SET_POSITION_TARGET_LOCAL_NED: rate, interval median / p99, and the worst lateness against the
   control period.

Run: ``MAVLINK20=1 nice -n 10 python benchmarks/bench_companion.py [--frames 2000] [--seconds 5]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import numpy as np

from companion.app import Companion, CompanionConfig, run_realtime
from companion.pipeline import FixedLatency, TrackingPipeline
from companion.sources.base import FrameSource, RawFrame
from companion.vehicle.mavlink import MavlinkVehicleLink
from companion.wire import FrameEncoding, FrameHeader, decode_frame, encode_frame
from pvtpp.clock import MonotonicClock, VirtualClock
from pvtpp.predictors.base import Predictor
from pvtpp.records.flightlog import FlightLogWriter
from pvtpp.trackers.base import Tracker
from pvtpp.types import Box, Prediction, PredictionSource, TrackerOutput

W, H = 640, 480


class TimedTracker(Tracker):
    """Returns a drifting box; ``cost_s`` of sleep emulates compute; its own time is accumulated."""

    name = "bench-tracker"

    def __init__(self, cost_s: float = 0.0) -> None:
        self.cost_s = cost_s
        self.spent_ns = 0

    def init(self, frame, box):
        self.box = box

    def track(self, frame):
        t0 = time.perf_counter_ns()
        if self.cost_s:
            time.sleep(self.cost_s)
        self.box = Box(self.box.x_px + 0.5, self.box.y_px, self.box.w_px, self.box.h_px)
        out = TrackerOutput(self.box, 0.9)
        self.spent_ns += time.perf_counter_ns() - t0
        return out


class TimedPredictor(Predictor):
    name = "bench-predictor"

    def reset(self, init_box, frame_index=0, image_size_px=None):
        self.last = (frame_index, init_box)
        self.spent_ns = getattr(self, "spent_ns", 0)

    def update(self, result, features=None):
        t0 = time.perf_counter_ns()
        self.last = (result.frame_index, result.box)
        self.spent_ns += time.perf_counter_ns() - t0

    def predict(self, target_frames):
        t0 = time.perf_counter_ns()
        out = [Prediction(f, self.last[1], PredictionSource.PREDICTOR, self.last[0]) for f in target_frames]
        self.spent_ns += time.perf_counter_ns() - t0
        return out


class PayloadSource(FrameSource):
    """Decodes pre-encoded wire payloads (the decode is part of the measured overhead)."""

    def __init__(self, clock, payloads, fps=30.0):
        super().__init__()
        self.clock, self.payloads, self.fps, self.i = clock, payloads, fps, 0

    def _poll_raw(self):
        out = []
        while self.i / self.fps <= self.clock.now_s() + 1e-9:
            hdr, img = decode_frame(self.payloads[self.i % len(self.payloads)])
            out.append(RawFrame(self.i, self.i / self.fps, img, hdr))
            self.i += 1
        return out


def payloads(n: int = 8) -> list[bytes]:
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        img = rng.integers(0, 255, (H, W, 3), np.uint8)
        hdr = FrameHeader(
            i, 0, FrameEncoding.BGR8, W, H, 320.0, 320.0, W / 2, H / 2, 0, -30, 0, 0, 0, 0, 0, 0, -20, 0
        )
        out.append(encode_frame(hdr, img))
    return out


class Receiver:
    """A fake autopilot: heartbeats + telemetry, timestamps setpoints on arrival (wall clock)."""

    def __init__(self, port: int) -> None:
        from pymavlink import mavutil

        self.m = mavutil.mavlink
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=1, source_component=1
        )
        self.arrivals: list[int] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(self.m.MAV_TYPE_QUADROTOR, self.m.MAV_AUTOPILOT_GENERIC, 0, 0, 4)
        self.conn.mav.local_position_ned_send(0, 0.0, 0.0, -20.0, 0.0, 0.0, 0.0)
        self.conn.mav.attitude_send(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def drain(self) -> None:
        while True:
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                return
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                self.arrivals.append(time.perf_counter_ns())

    def _run(self) -> None:
        t_hb = 0.0
        while not self.stop.is_set():
            if time.monotonic() - t_hb > 0.5:
                self.heartbeat()
                t_hb = time.monotonic()
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is not None and msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                self.arrivals.append(time.perf_counter_ns())

    def close(self) -> None:
        self.stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=2)
        self.conn.close()


def bench_overhead(n_frames: int, port: int, tmp: Path) -> dict[str, float]:
    clock = VirtualClock()
    cfg = CompanionConfig()
    cfg.control.rate_hz = 30.0  # one setpoint per frame
    cfg.control.loop_hz = 30.0
    cfg.tracking.actuation_delay_s = 0.0
    tracker, predictor = TimedTracker(), TimedPredictor()
    src = PayloadSource(clock, payloads())
    pipe = TrackingPipeline(tracker, predictor, clock, latency=FixedLatency(0.0))
    vehicle = MavlinkVehicleLink(f"udpin:127.0.0.1:{port}")
    writer = FlightLogWriter(tmp / "overhead.jsonl", {"bench": "overhead"})
    comp = Companion(cfg, clock, src, pipe, vehicle, None, writer)
    rx = Receiver(port)
    rx.heartbeat()
    time.sleep(0.05)
    comp.step()
    comp.request_track(Box(300, 220, 40, 40), clock.now_s())
    per_frame, decode = [], []
    sample = payloads(1)[0]
    for i in range(n_frames):
        if i % 30 == 0:
            rx.heartbeat()
        clock.advance_ns(33_333_333 if i % 3 else 33_333_334)
        spent0 = tracker.spent_ns + predictor.spent_ns
        t0 = time.perf_counter_ns()
        comp.step()
        t1 = time.perf_counter_ns()
        per_frame.append((t1 - t0) - (tracker.spent_ns + predictor.spent_ns - spent0))
        t2 = time.perf_counter_ns()
        decode_frame(sample)
        decode.append(time.perf_counter_ns() - t2)
        rx.drain()
    sent = comp.stats.velocity_sent
    comp.close()
    rx.close()
    a = np.array(per_frame[50:]) / 1e3
    d = np.array(decode[50:]) / 1e3
    return {
        "frames": n_frames,
        "setpoints": sent,
        "median_us": float(np.median(a)),
        "p99_us": float(np.percentile(a, 99)),
        "decode_median_us": float(np.median(d)),
    }


def bench_stream(seconds: float, port: int, tracker_cost_s: float, tmp: Path) -> dict[str, float]:
    clock = MonotonicClock()
    cfg = CompanionConfig()
    cfg.control.rate_hz = 20.0
    tracker, predictor = TimedTracker(tracker_cost_s), TimedPredictor()

    class LiveSource(FrameSource):
        def __init__(self):
            super().__init__()
            self.i = 0
            self.img = np.zeros((H, W, 3), np.uint8)

        def _poll_raw(self):
            out = []
            while self.i / 30.0 <= clock.now_s():
                out.append(RawFrame(self.i, clock.now_s(), self.img))
                self.i += 1
            return out

    pipe = TrackingPipeline(tracker, predictor, clock, latency=None)
    vehicle = MavlinkVehicleLink(f"udpin:127.0.0.1:{port}")
    writer = FlightLogWriter(tmp / f"stream{port}.jsonl", {"bench": "stream"})
    comp = Companion(cfg, clock, LiveSource(), pipe, vehicle, None, writer)
    rx = Receiver(port)
    rx.thread.start()
    time.sleep(0.1)
    comp.step()
    comp.request_track(Box(300, 220, 40, 40), clock.now_s())
    stop = threading.Event()
    run_realtime(comp, stop, duration_s=seconds)
    processed = comp.pipeline.stats.processed
    comp.close()
    time.sleep(0.1)
    rx.close()
    arr = np.array(rx.arrivals[5:], dtype=np.int64)
    iv = np.diff(arr) / 1e6  # ms
    period_ms = 1000.0 / cfg.control.rate_hz
    # lateness: how far each setpoint arrived after its slot on the ideal 20 Hz grid from the first
    slots = arr[0] + np.round((arr - arr[0]) / (period_ms * 1e6)).astype(np.int64) * int(period_ms * 1e6)
    late = (arr - slots) / 1e6
    return {
        "tracker_ms": tracker_cost_s * 1000,
        "frames_tracked": processed,
        "rate_hz": float((len(arr) - 1) / ((arr[-1] - arr[0]) / 1e9)),
        "interval_median_ms": float(np.median(iv)),
        "interval_p99_ms": float(np.percentile(iv, 99)),
        "interval_max_ms": float(iv.max()),
        "max_late_ms": float(late.max()),
        "period_ms": period_ms,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--port", type=int, default=14790)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        o = bench_overhead(args.frames, args.port, tmp)
        print(
            f"\nPer-frame overhead outside tracker/predictor compute ({W}x{H} BGR8 frames, {o['frames']} frames)"
        )
        print("| stage | median (µs) | p99 (µs) |")
        print("|---|---|---|")
        print(f"| decode -> setpoint sent -> log line | {o['median_us']:.0f} | {o['p99_us']:.0f} |")
        print(f"| of which frame payload decode | {o['decode_median_us']:.0f} | |")
        print(f"(setpoints sent: {o['setpoints']})")
        rows = [
            bench_stream(args.seconds, args.port + 1 + k, cost, tmp) for k, cost in enumerate((0.0, 0.040))
        ]
        print(f"\nSetpoint stream on the wall clock ({args.seconds:g} s, 20 Hz configured, period 50 ms)")
        print(
            "| tracker | frames tracked | rate (Hz) | interval median (ms) | p99 (ms) | max (ms) | max late (ms) |"
        )
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            print(
                f"| {r['tracker_ms']:.0f} ms | {r['frames_tracked']} | {r['rate_hz']:.2f} | {r['interval_median_ms']:.2f} | "
                f"{r['interval_p99_ms']:.2f} | {r['interval_max_ms']:.2f} | {r['max_late_ms']:.2f} |"
            )


if __name__ == "__main__":
    main()
