"""Acceptance: failsafes with a real pymavlink autopilot endpoint on loopback."""

from __future__ import annotations

import math

from pymavlink import mavutil

from companion.config import CompanionConfig
from companion.pipeline import FixedLatency
from tests.companion.doubles import BlobTracker, ConstantVelocityPredictor, settle
from tests.companion.harness import make_rig

m = mavutil.mavlink


def start_tracking(rig):
    rig.step(n=3)
    rig.companion.request_track(rig.camera_src.true_box(rig.clock.now_s()), rig.clock.now_s())


def setpoints(rig, t0=-1.0, t1=1e9):
    return [msg for t, msg in rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED") if t0 <= t < t1]


def test_setpoint_stream_format_rate_and_px4_handshake():
    with make_rig(14721, 14722) as rig:
        start_tracking(rig)
        rig.step(n=200)  # 2 s
        sps = setpoints(rig, 1.0, 2.0)
        assert len(sps) >= 19, f"{len(sps)} setpoints in 1 s, want >= 10 Hz (20 configured)"
        for sp in sps:
            assert sp.coordinate_frame == m.MAV_FRAME_BODY_NED and sp.type_mask == 1479
            assert sp.get_srcComponent() == 191
        hb = [msg for _, msg in rig.autopilot.of_type("HEARTBEAT")]
        assert hb and hb[0].type == m.MAV_TYPE_ONBOARD_CONTROLLER
        # PX4: OFFBOARD requested only after streaming; then the heartbeat shows it
        modes = [
            (t, msg)
            for t, msg in rig.autopilot.of_type("COMMAND_LONG")
            if msg.command == m.MAV_CMD_DO_SET_MODE
        ]
        assert modes and modes[0][1].param2 == 6
        first_sp_t = rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED")[0][0]
        n_before = len(setpoints(rig, 0, modes[0][0]))
        assert n_before >= 10 and modes[0][0] > first_sp_t
        assert rig.companion.vehicle.engaged
        # the gimbal manager was asked for control before the first gimbal setpoint
        cfg = [
            t
            for t, msg in rig.autopilot.of_type("COMMAND_LONG")
            if msg.command == m.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE
        ]
        gim = rig.autopilot.of_type("GIMBAL_MANAGER_SET_PITCHYAW")
        assert cfg and gim and cfg[0] <= gim[0][0]
        g = gim[-1][1]
        assert math.isnan(g.pitch) and math.isnan(g.yaw) and math.isfinite(g.yaw_rate)
        # the target sweeps right: the gimbal yaws right
        assert sum(msg.yaw_rate for _, msg in gim) > 0


def test_heartbeat_lost_stops_setpoints_and_says_so():
    with make_rig(14723, 14724) as rig:
        start_tracking(rig)
        rig.step(n=150)
        assert len(setpoints(rig, 0.5, 1.5)) >= 19
        rig.autopilot.heartbeats_on = False
        t_off = rig.clock.now_s()
        rig.step(n=500)  # 5 s without heartbeats
        late = setpoints(rig, t_off + 3.0 + 0.1)
        assert late == [], f"{len(late)} setpoints sent after the heartbeat was lost"
        assert len(setpoints(rig, t_off, t_off + 2.0)) >= 30  # still commanding within the timeout
        texts = [msg.text for _, msg in rig.gcs_of_type("STATUSTEXT")]
        assert any("heartbeat lost" in t for t in texts), texts
        assert rig.companion.stats.suppressed_no_heartbeat > 0
        # our own heartbeat goes on
        hbs = [t for t, msg in rig.autopilot.of_type("HEARTBEAT") if t > t_off + 3.5]
        assert len(hbs) >= 1
        # heartbeat back -> commanding resumes
        rig.autopilot.heartbeats_on = True
        t_on = rig.clock.now_s()
        rig.step(n=100)
        assert len(setpoints(rig, t_on)) > 5


def test_tracker_nan_never_reaches_mavlink_nor_predictor():
    pred = ConstantVelocityPredictor()
    cfg = CompanionConfig()
    cfg.safety.coast_s = 0.5
    with make_rig(14725, 14726, tracker=BlobTracker(nan_after_init=True), predictor=pred, config=cfg) as rig:
        start_tracking(rig)
        rig.step(n=200)
        assert rig.companion.pipeline.stats.invalid.get("non_finite", 0) > 10
        assert pred.n_updates == 0
        for sp in setpoints(rig):
            assert all(math.isfinite(v) for v in (sp.vx, sp.vy, sp.vz, sp.yaw_rate))
        for _, g in rig.autopilot.of_type("GIMBAL_MANAGER_SET_PITCHYAW"):
            assert math.isfinite(g.pitch_rate) and math.isfinite(g.yaw_rate)
        # coasted, then lost: holding (zero velocity) and reported
        states = [c.new.value for c in rig.companion.supervisor.changes]
        assert states[:3] == ["ACTIVE", "COASTING", "LOST"]
        last = setpoints(rig)[-1]
        assert (last.vx, last.vy, last.vz, last.yaw_rate) == (0.0, 0.0, 0.0, 0.0)
        assert any("target lost" in msg.text for _, msg in rig.gcs_of_type("STATUSTEXT"))
        st = rig.gcs_of_type("CAMERA_TRACKING_IMAGE_STATUS")
        assert not st or st[-1][1].tracking_status == m.CAMERA_TRACKING_STATUS_FLAGS_ERROR


def test_predictor_nan_means_nothing_is_sent():
    pred = ConstantVelocityPredictor()
    pred.return_nan = True
    with make_rig(14727, 14728, predictor=pred) as rig:
        start_tracking(rig)
        rig.step(n=100)
        assert setpoints(rig) == []
        assert rig.autopilot.of_type("GIMBAL_MANAGER_SET_PITCHYAW") == []
        assert rig.companion.stats.suppressed_non_finite >= 15
        assert rig.autopilot.of_type("HEARTBEAT")  # the link itself stays up


def test_stop_sends_zero_velocity_at_once():
    with make_rig(14729, 14730) as rig:
        start_tracking(rig)
        rig.step(n=100)
        assert any(abs(sp.yaw_rate) > 0.01 for sp in setpoints(rig))
        n_before = len(setpoints(rig))
        t = rig.clock.now_s()
        rig.companion.request_stop(t)
        # no step in between (the clock stands still): what arrives now was sent by request_stop
        for _ in range(500):
            rig.autopilot.pump(t)
            if len(setpoints(rig)) > n_before:
                break
            settle()
        rig.autopilot.pump(t)
        sps = setpoints(rig)
        assert len(sps) == n_before + 1, "stop did not send a setpoint at once"
        assert (sps[-1].vx, sps[-1].vy, sps[-1].vz, sps[-1].yaw_rate) == (0.0, 0.0, 0.0, 0.0)
        rig.step(n=50)  # hold: keeps streaming zeros so the autopilot stays in OFFBOARD
        assert all((sp.vx, sp.yaw_rate) == (0.0, 0.0) for sp in setpoints(rig)[n_before:])


def test_bad_frames_skipped_and_counted():
    import numpy as np

    bad = {
        5: np.zeros((0, 0, 3), np.uint8),
        6: np.zeros((100, 100, 3), np.uint8),
        7: np.zeros((240, 320), np.uint8),
    }
    with make_rig(14731, 14732, bad_frames=bad) as rig:
        start_tracking(rig)
        rig.step(n=50)
        sk = rig.companion.source.stats.skipped
        assert sk == {"empty": 1, "wrong_shape": 2}
        assert rig.companion.supervisor.state.value == "ACTIVE"


def test_emulated_latency_model_is_used():
    with make_rig(14733, 14734, latency_s=0.1) as rig:
        start_tracking(rig)
        rig.step(n=100)
        p = rig.companion.pipeline
        assert isinstance(p.latency, FixedLatency)
        assert p.stats.processed in (9, 10)  # 100 ms per frame for 1 s
        assert p.stats.dropped_stale >= 15


def test_a_mode_change_by_the_pilot_is_not_fought_until_tracking_restarts():
    with make_rig(14791, 14792) as rig:
        start_tracking(rig)
        rig.step(n=150)  # 1.5 s: streaming, then OFFBOARD requested and reached

        def mode_requests(t0=-1.0):
            return [
                t
                for t, msg in rig.autopilot.of_type("COMMAND_LONG")
                if msg.command == m.MAV_CMD_DO_SET_MODE and t >= t0
            ]

        assert mode_requests() and rig.companion.vehicle.engaged
        # a GCS lands the vehicle (PX4 AUTO.LAND: main mode 4, sub mode 6)
        rig.autopilot.custom_mode = (4 << 16) | (6 << 24)
        t_land = rig.clock.now_s()
        rig.step(n=100)  # 1 s (20 setpoints) while still tracking
        assert mode_requests(t_land) == [], "the companion asked for OFFBOARD again after a GCS LAND"
        assert rig.companion.vehicle.yielded_mode
        texts = [msg.text for _, msg in rig.gcs_of_type("STATUSTEXT")] + [
            msg.text for _, msg in rig.autopilot.of_type("STATUSTEXT")
        ]
        assert any("changed mode, yielding" in t for t in texts), texts
        # a new track request is a new engagement: the handshake runs again
        t_new = rig.clock.now_s()
        assert rig.companion.request_track(rig.camera_src.true_box(t_new), t_new)
        rig.step(n=80)  # the target leaves the 320 px image at t = 3.7 s
        assert mode_requests(t_new), "a new tracking session did not engage again"
        assert not rig.companion.vehicle.yielded_mode


def test_stop_tracking_does_not_request_the_mode_again():
    with make_rig(14793, 14794) as rig:
        start_tracking(rig)
        rig.step(n=150)
        rig.companion.request_stop(rig.clock.now_s())
        rig.autopilot.custom_mode = (4 << 16) | (6 << 24)  # then a GCS lands it
        t_land = rig.clock.now_s()
        rig.step(n=300)
        late = [
            t
            for t, msg in rig.autopilot.of_type("COMMAND_LONG")
            if msg.command == m.MAV_CMD_DO_SET_MODE and t >= t_land
        ]
        assert late == []
        # zero-velocity hold setpoints went on being streamed after the stop
        assert all(abs(sp.vx) < 1e-9 and abs(sp.vy) < 1e-9 for sp in setpoints(rig, t_land))
