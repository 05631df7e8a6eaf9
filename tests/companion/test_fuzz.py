"""Standing fuzz test of the live companion (issue 15): seeded random bytes and well-framed messages
of every dialect id with random field values, sent over real loopback MAVLink to its vehicle link
and to its camera component while it follows. Nothing raises out of a step, the autopilot still
speaks for the vehicle, and the camera and the follow loop still answer afterwards."""

from __future__ import annotations

import pytest
from pymavlink import mavutil

from tests.companion.harness import gcs_command, make_rig, wait_for
from tests.mavfuzz import random_bytes, random_frames

m = mavutil.mavlink
SEED = 15


@pytest.fixture
def rig():
    r = make_rig(47481, 47482)
    try:
        yield r
    finally:
        r.close()


def _start_following(rig) -> None:
    rig.step(n=30)  # heartbeats, telemetry and frames arrive
    now = rig.clock.now_s()
    assert rig.companion.request_track(rig.camera_src.true_box(now), now)
    rig.step(n=20)
    assert rig.companion.supervisor.state.value == "ACTIVE"


def test_random_bytes_and_messages_of_every_id_change_nothing(rig):
    _start_following(rig)
    ap_system = rig.companion.vehicle.target_system
    attacker = mavutil.mavlink_connection("udpout:127.0.0.1:47481", source_system=77, source_component=1)
    try:
        # 1) random bytes to the vehicle link and to the camera component (through the GCS socket)
        for k in range(16):
            attacker.write(random_bytes(SEED + k, 2048))
            rig.gcs.write(random_bytes(SEED + 100 + k, 2048))
            rig.step()
        # 2) two random well-framed messages of every dialect id to both (random source ids and fields)
        n = 0
        for _, frame in random_frames(SEED, per_id=2):
            attacker.write(frame)
            rig.gcs.write(frame)
            n += 1
            if n % 8 == 0:
                rig.step()  # a step that raised would fail the test here
        assert n == 2 * len(m.mavlink_map)
        rig.step(n=20)
    finally:
        attacker.close()

    link, camera = rig.companion.vehicle, rig.companion.camera
    assert link.target_system == ap_system == 1, "another system took over the vehicle"
    assert link.foreign, "the hostile traffic was not counted"
    assert link.n_errors == 0 and camera.n_errors == 0, "a handler raised on fuzz input"
    # the vehicle state is still the autopilot's (the fake autopilot flies at 20 m)
    rig.step(n=60)
    assert abs(link.state.down_m - -20.0) < 1.0
    # the follow loop still runs and streams setpoints
    assert rig.companion.supervisor.state.value == "ACTIVE"
    t0 = rig.clock.now_s()
    rig.step(n=50)
    sent = [t for t, _ in rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED") if t > t0]
    assert len(sent) >= 8  # 20 Hz for 0.5 s
    # the camera still answers a good command
    n_info = len(rig.gcs_of_type("CAMERA_INFORMATION"))
    gcs_command(rig, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_CAMERA_INFORMATION)
    assert wait_for(rig, lambda: len(rig.gcs_of_type("CAMERA_INFORMATION")) > n_info, max_steps=50)
