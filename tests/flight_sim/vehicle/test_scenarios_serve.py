"""Conformance (vehicle side): every registered scenario can be served and starts as it says."""

import math

import pytest

from companion.wire import Visibility
from flight_sim.scene.scenarios import SCENARIOS, get_scenario


class _FrameSink:
    def __init__(self):
        self.frames = 0

    def put(self, payload):
        self.frames += 1


class _GtSink:
    def __init__(self):
        self.gts = []

    def put(self, payload):
        from companion.wire import GroundTruth

        self.gts.append(GroundTruth.unpack(payload))


@pytest.mark.parametrize("scenario_id", SCENARIOS.ids())
def test_every_scenario_serves(scenario_id):
    from flight_sim.serve import ServeConfig, SimServer

    sc = get_scenario(scenario_id)
    srv = SimServer(
        ServeConfig(
            scenario=scenario_id,
            mode="lockstep",
            duration_s=0.5,
            mavlink=("udpout:127.0.0.1:14680",),
            zenoh_listen=("tcp/127.0.0.1:17530",),
        )
    )
    frames, gts = _FrameSink(), _GtSink()
    srv._frames_pub, srv._gt_pub = frames, gts  # count what would go on the wire
    try:
        stats = srv.run()
    finally:
        srv.close()
    fps = sc.camera.fps
    assert srv.tb.rates.camera_fps == fps and srv.tb.physics_hz % fps == 0
    assert stats.frames == frames.frames == math.floor(0.5 * fps) + 1
    assert [g.frame_index for g in gts.gts] == list(range(stats.frames))
    s = srv.vehicle.state
    n0, e0, d0 = sc.vehicle_start_ned_m
    assert math.dist((s.north_m, s.east_m, s.down_m), (n0, e0, d0)) < 0.5  # holds where it starts
    assert srv.vehicle.autopilot.armed == (d0 < -0.5)
    assert abs(srv.vehicle.gimbal.pitch_deg - sc.gimbal_start_pitch_deg) < 0.1
    # each scenario starts with its target in view of the gimbal camera
    assert gts.gts[0].visibility != Visibility.OUT_OF_VIEW, scenario_id
