"""A companion wired to real loopback MAVLink endpoints (fake autopilot + GCS), stepped on a VirtualClock."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from companion.app import Companion
from companion.camera_component import CameraComponent
from companion.config import CompanionConfig
from companion.mavlink_ids import COMPONENT_CAMERA, COMPONENT_ONBOARD_COMPUTER
from companion.pipeline import FixedLatency, TrackingPipeline
from companion.vehicle.mavlink import MavlinkVehicleLink
from pvtpp.clock import VirtualClock
from pvtpp.records.flightlog import FlightLogWriter
from tests.companion.doubles import (
    BlobTracker,
    ConstantVelocityPredictor,
    FakeAutopilot,
    SyntheticCamera,
    drain,
)


@dataclass
class Rig:
    clock: VirtualClock
    camera_src: SyntheticCamera
    companion: Companion
    autopilot: FakeAutopilot
    gcs: object
    gcs_msgs: list = field(default_factory=list)
    hb_period_s: float = 0.5
    _t_hb: float = -1.0

    def step(self, dt_s: float = 0.01, n: int = 1) -> None:
        for _ in range(n):
            self.clock.advance_s(dt_s)
            t = self.clock.now_s()
            if t - self._t_hb >= self.hb_period_s:
                self.autopilot.heartbeat()
                self.autopilot.telemetry()
                self._t_hb = t
            time.sleep(0.0005)  # let loopback UDP deliver
            self.companion.step()
            self.autopilot.pump(t)
            self.gcs_msgs.extend((t, m) for m in drain(self.gcs))

    def gcs_of_type(self, mtype: str) -> list:
        return [(t, m) for t, m in self.gcs_msgs if m.get_type() == mtype]

    def close(self) -> None:
        self.companion.close()
        self.autopilot.close()
        self.gcs.close()

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_rig(
    vehicle_port: int,
    gcs_port: int,
    *,
    tracker: BlobTracker | None = None,
    predictor: ConstantVelocityPredictor | None = None,
    latency_s: float = 0.045,
    config: CompanionConfig | None = None,
    log_path=None,
    bad_frames=None,
    autopilot: str = "px4",
    follow_system_id: int | None = None,
    camera_on_vehicle_link: bool = False,
    backend: str = "pymavlink",
) -> Rig:
    from pymavlink import mavutil

    clock = VirtualClock()
    config = config or CompanionConfig()
    src = SyntheticCamera(clock, bad_frames=bad_frames)
    pipeline = TrackingPipeline(
        tracker or BlobTracker(),
        predictor or ConstantVelocityPredictor(),
        clock,
        latency=FixedLatency(latency_s),
        min_score=config.tracking.min_score,
    )
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255, source_component=190)
    if backend == "mavsdk":
        from companion.vehicle.mavsdk_link import MavsdkVehicleLink

        vehicle = MavsdkVehicleLink(
            f"udpin:127.0.0.1:{vehicle_port}",
            clock,
            component_id=COMPONENT_ONBOARD_COMPUTER,
            follow_system_id=follow_system_id,
        )
    else:
        vehicle = MavlinkVehicleLink(
            f"udpin:127.0.0.1:{vehicle_port}",
            system_id=1,
            autopilot="auto",
            follow_system_id=follow_system_id,
        )
    if camera_on_vehicle_link:
        camera = CameraComponent("vehicle", shared_link=vehicle, system_id=1, width_px=320, height_px=240)
    else:
        camera = CameraComponent(f"udpout:127.0.0.1:{gcs_port}", system_id=1, width_px=320, height_px=240)
    writer = FlightLogWriter(log_path, {"fps": 30.0}) if log_path is not None else None
    comp = Companion(config, clock, src, pipeline, vehicle, camera, writer)
    ap = FakeAutopilot(vehicle_port, autopilot)
    return Rig(clock, src, comp, ap, gcs)


def gcs_command(rig: Rig, command: int, *params: float, target_component: int = COMPONENT_CAMERA) -> None:
    p = [float(v) for v in params] + [0.0] * (7 - len(params))
    rig.gcs.mav.command_long_send(1, target_component, command, 0, *p)


def wait_for(rig: Rig, pred, max_steps: int = 300, dt_s: float = 0.01):
    """Step until ``pred()`` returns something truthy; return it (or None after max_steps)."""
    for _ in range(max_steps):
        rig.step(dt_s)
        got = pred()
        if got:
            return got
    return None
