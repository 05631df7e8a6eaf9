"""A companion flying in real time (MonotonicClock) with test doubles; killed by test_flightlog."""

from __future__ import annotations

import os
import sys
import threading

os.environ.setdefault("MAVLINK20", "1")

from companion.app import Companion, run_realtime
from companion.config import CompanionConfig
from companion.pipeline import TrackingPipeline
from companion.vehicle.mavlink import MavlinkVehicleLink
from pvtpp.clock import MonotonicClock
from pvtpp.records.flightlog import FlightLogWriter
from tests.companion.doubles import BlobTracker, ConstantVelocityPredictor, FakeAutopilot, SyntheticCamera


def main() -> None:
    log_path, vport, _ = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    clock = MonotonicClock()
    cfg = CompanionConfig()
    src = SyntheticCamera(clock)
    pipe = TrackingPipeline(BlobTracker(), ConstantVelocityPredictor(), clock, latency=None)
    vehicle = MavlinkVehicleLink(f"udpin:127.0.0.1:{vport}")
    writer = FlightLogWriter(log_path, {"fps": 30.0})
    comp = Companion(cfg, clock, src, pipe, vehicle, None, writer)
    ap = FakeAutopilot(vport)
    stop = threading.Event()

    def autopilot() -> None:
        while not stop.is_set():
            ap.heartbeat()
            ap.telemetry()
            ap.pump(0.0)
            clock.wait_until(clock.now_s() + 0.2)

    threading.Thread(target=autopilot, daemon=True).start()
    comp.step()
    comp.request_track(src.true_box(comp.newest.t_capture_s), clock.now_s())
    run_realtime(comp, stop, duration_s=60.0)


if __name__ == "__main__":
    main()
