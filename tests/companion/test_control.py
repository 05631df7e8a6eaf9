"""Control laws and limits (pure functions of their inputs)."""

from __future__ import annotations

import math
import statistics

import pytest

from companion.control import (
    FollowConfig,
    GimbalConfig,
    GimbalController,
    GimbalState,
    TargetEstimate,
    VehicleFollower,
    VelocitySetpoint,
    angular_error_rad,
)
from companion.safety import (
    HeartbeatWatchdog,
    LimitConfig,
    Limiter,
    Supervisor,
    TrackState,
    VehicleKinematics,
)
from companion.wire import CameraIntrinsics
from pvtpp.types import Box

INTR = CameraIntrinsics.from_hfov(640, 480, 90.0)  # fx = 320


def centered(cx: float, cy: float, s: float = 20.0) -> Box:
    return Box.from_center((cx, cy, s, s))


def test_angular_error_through_intrinsics():
    e_p, e_y = angular_error_rad(centered(640, 240), INTR)  # right edge of a 90 deg camera
    assert e_y == pytest.approx(math.radians(45.0)) and e_p == pytest.approx(0.0)
    e_p, e_y = angular_error_rad(centered(320, 480), INTR)  # below centre -> pitch down (negative)
    assert e_p == pytest.approx(-math.atan(240 / 320))


def test_gimbal_rate_pi_feedforward_and_limits():
    g = GimbalController(GimbalConfig(kp_per_s=2.0, ki_per_s2=0.0, kff=1.0, max_rate_deg_s=30.0))
    sp = g.update(centered(352, 240), None, INTR, GimbalState(-20, 0), 0.05)
    assert sp.mode == "rate" and sp.yaw_rate_rad_s == pytest.approx(2.0 * math.atan(32 / 320))
    # feed-forward: the forecast moves right by 16 px in 0.05 s
    sp2 = g.update(centered(352, 240), centered(368, 240), INTR, GimbalState(-20, 0), 0.05)
    ff = (math.atan(48 / 320) - math.atan(32 / 320)) / 0.05
    assert sp2.yaw_rate_rad_s == pytest.approx(min(2.0 * math.atan(32 / 320) + ff, math.radians(30)))
    big = g.update(centered(630, 240), None, INTR, GimbalState(-20, 0), 0.05)
    assert big.yaw_rate_rad_s == pytest.approx(math.radians(30.0))
    # at the pitch limit a rate pushing further is zeroed
    down = g.update(centered(320, 470), None, INTR, GimbalState(-90, 0), 0.05)
    assert down.pitch_rate_rad_s == 0.0


def test_gimbal_integral_accumulates_and_is_bounded():
    g = GimbalController(GimbalConfig(kp_per_s=0.0, ki_per_s2=1.0, kff=0.0, integral_limit_deg=5.0))
    for _ in range(1000):
        sp = g.update(centered(400, 240), None, INTR, GimbalState(0, 0), 0.05)
    assert sp.yaw_rate_rad_s == pytest.approx(math.radians(5.0))


def test_gimbal_angle_mode_clamped():
    g = GimbalController(GimbalConfig(mode="angle", k_angle=1.0, kff=0.0, pitch_min_deg=-90, yaw_max_deg=30))
    sp = g.update(centered(640, 480), None, INTR, GimbalState(-80, 10), 0.05)
    assert sp.mode == "angle"
    assert sp.yaw_rad == pytest.approx(math.radians(30))
    assert sp.pitch_rad == pytest.approx(math.radians(-90))


def test_range_from_depression_and_from_box():
    f = VehicleFollower(FollowConfig(standoff_m=10.0, kp_range_per_s=0.5, kp_yaw_per_s=1.0))
    # camera 45 deg down at 20 m: target on the optical axis is 20 m away
    est = f.estimate(centered(320, 240), INTR, GimbalState(-45, 0), 20.0)
    assert est.method == "depression" and est.range_m == pytest.approx(20.0)
    sp = f.update(est)
    assert sp.forward_m_s == pytest.approx(5.0) and sp.yaw_rate_rad_s == pytest.approx(0.0)
    # level camera: from box height (1.7 m person, 34 px tall at fy 320 -> 16 m)
    est = f.estimate(Box.from_center((320, 240, 10, 34)), INTR, GimbalState(0, 10), 20.0)
    assert est.method == "box" and est.range_m == pytest.approx(320 * 1.7 / 34)
    assert f.update(est).yaw_rate_rad_s == pytest.approx(math.radians(10))
    # closer than the stand-off -> back off
    est = f.estimate(centered(320, 240), INTR, GimbalState(-60, 0), 10.0)
    assert f.update(est).forward_m_s < 0


def test_limiter_speed_yaw_accel():
    lim = Limiter(LimitConfig(max_speed_m_s=5.0, max_yaw_rate_deg_s=30.0, max_accel_m_s2=2.0))
    out = lim.apply(VelocitySetpoint(30.0, 40.0, 0.0, 3.0), None, 0.05)
    assert math.hypot(out.forward_m_s, out.right_m_s) == pytest.approx(5.0)
    assert out.yaw_rate_rad_s == pytest.approx(math.radians(30))
    nxt = lim.apply(VelocitySetpoint(-5.0, 0.0, 0.0, 0.0), None, 0.05)
    dv = math.dist(nxt.values()[:3], out.values()[:3])
    assert dv == pytest.approx(2.0 * 0.05)


def test_limiter_altitude_band_and_geofence():
    lim = Limiter(LimitConfig(altitude_min_m=5, altitude_max_m=30, geofence_radius_m=100, max_accel_m_s2=1e9))
    low = VehicleKinematics(0.0, 0.0, -3.0, 0.0)
    assert lim.apply(VelocitySetpoint(0, 0, 1.0, 0), low, 0.05).down_m_s < 0  # climbs back into the band
    high = VehicleKinematics(0.0, 0.0, -35.0, 0.0)
    assert lim.apply(VelocitySetpoint(0, 0, -1.0, 0), high, 0.05).down_m_s > 0
    # at the fence due north, heading east (yaw 90 deg): forward is east (tangential) and kept,
    # "left" (negative right) points north (outward) and is removed
    edge = VehicleKinematics(100.0, 0.0, -10.0, math.radians(90))
    out = lim.apply(VelocitySetpoint(2.0, -3.0, 0, 0), edge, 0.05)
    assert out.forward_m_s == pytest.approx(2.0) and out.right_m_s == pytest.approx(0.0, abs=1e-9)
    inward = lim.apply(VelocitySetpoint(0.0, 3.0, 0, 0), edge, 0.05)
    assert inward.right_m_s == pytest.approx(3.0)


def test_supervisor_coast_then_lost_then_reacquire():
    s = Supervisor(coast_s=1.0)
    s.start(0.0)
    s.observe(0.1, True)
    s.observe(0.2, False, "low_score")
    assert s.state == TrackState.COASTING and s.following
    s.update(1.0)
    assert s.state == TrackState.COASTING
    s.update(1.2)
    assert s.state == TrackState.LOST and not s.following
    s.observe(1.3, True)  # no automatic re-acquisition: a command is needed
    assert s.state == TrackState.LOST
    s.start(2.0)
    assert s.state == TrackState.ACTIVE


def test_heartbeat_watchdog():
    w = HeartbeatWatchdog(3.0)
    assert w.check(0.0, None) == (False, None)
    ok, msg = w.check(1.0, 0.9)
    assert ok and "received" in msg
    assert w.check(3.8, 0.9) == (True, None)
    ok, msg = w.check(4.0, 0.9)
    assert not ok and "lost" in msg and w.lost_events == 1


def _fly_follow(cfg, limits, v_target_m_s=8.0, seconds=40.0, dt=0.05, tau_v_s=0.3):
    """Closed loop on a kinematic vehicle: velocity follows the limited setpoint with a first-order
    lag (the autopilot's velocity loop), the body yaws at the commanded rate, the target drives north.
    The follower sees the exact range and body bearing. Returns (range errors per step, setpoints)."""
    f, lim = VehicleFollower(cfg), Limiter(limits)
    tn, te = 30.0, 5.0  # target starts 30 m north, 5 m east of the vehicle
    vn = ve = yaw = 0.0
    n = e = 0.0
    errs, sps = [], []
    for k in range(int(seconds / dt)):
        t = k * dt
        dn, de = tn - n, te - e
        rng = math.hypot(dn, de)
        bearing = math.remainder(math.atan2(de, dn) - yaw, math.tau)
        est = TargetEstimate(rng, bearing, "depression")
        sp = lim.apply(f.update(est, t, (vn, ve), yaw), VehicleKinematics(n, e, -25.0, yaw), dt)
        sps.append(sp)
        errs.append(rng - cfg.standoff_m)
        cn, ce = (
            sp.forward_m_s * math.cos(yaw) - sp.right_m_s * math.sin(yaw),
            (sp.forward_m_s * math.sin(yaw) + sp.right_m_s * math.cos(yaw)),
        )
        vn += (cn - vn) * dt / tau_v_s
        ve += (ce - ve) * dt / tau_v_s
        n, e, yaw = n + vn * dt, e + ve * dt, yaw + sp.yaw_rate_rad_s * dt
        tn += v_target_m_s * dt
    return errs, sps


def test_follower_holds_the_standoff_behind_a_target_at_8_m_s():
    limits = LimitConfig(geofence_radius_m=1e6)
    errs, sps = _fly_follow(FollowConfig(standoff_m=20.0), limits)
    tail = errs[-200:]  # the last 10 s
    assert max(abs(x) for x in tail) < 1.0, (min(tail), max(tail))
    # the vehicle actually runs at the target's speed, within the speed limit
    assert statistics.fmean(sp.forward_m_s for sp in sps[-200:]) == pytest.approx(8.0, abs=0.3)
    assert max(math.hypot(sp.forward_m_s, sp.right_m_s) for sp in sps) <= limits.max_speed_m_s + 1e-9
    # the acceleration limit holds on every step
    for a, b in zip(sps, sps[1:]):  # (itertools.pairwise: Python 3.10; this test runs on 3.8 too)
        dv = math.dist(a.values()[:3], b.values()[:3])
        assert dv <= limits.max_accel_m_s2 * 0.05 + 1e-9


def test_pure_p_follower_lags_a_moving_target_by_v_over_kp():
    # the defect that the feed-forward fixes: with it off, the stand-off error settles near v / kp
    errs, _ = _fly_follow(
        FollowConfig(standoff_m=20.0, target_speed_ff=0.0), LimitConfig(geofence_radius_m=1e6)
    )
    assert statistics.fmean(errs[-200:]) == pytest.approx(8.0 / 0.4, abs=1.0)


def test_default_speed_limit_lets_the_vehicle_keep_up_with_a_car():
    assert LimitConfig().max_speed_m_s >= 8.0 * 1.25
    errs, _ = _fly_follow(
        FollowConfig(standoff_m=20.0), LimitConfig(geofence_radius_m=1e6), v_target_m_s=10.0
    )
    assert max(abs(x) for x in errs[-200:]) < 1.0


def test_range_rate_feed_forward_needs_motion_inputs_and_restarts_after_gaps():
    f = VehicleFollower(FollowConfig(standoff_m=10.0, kp_range_per_s=0.5, range_rate_tau_s=0.0))
    # no time, no velocity: P only
    assert f.update(TargetEstimate(20.0, 0.0, "depression")).forward_m_s == pytest.approx(5.0)
    f.reset()
    f.update(TargetEstimate(20.0, 0.0, "depression"), 0.0, (3.0, 0.0), 0.0)
    # range grows at 2 m/s while the vehicle flies north at 3 m/s: the target does 5 m/s
    sp = f.update(TargetEstimate(20.2, 0.0, "depression"), 0.1, (3.0, 0.0), 0.0)
    assert f.range_rate_m_s == pytest.approx(2.0)
    assert f.target_speed_los_m_s == pytest.approx(5.0)
    assert sp.forward_m_s == pytest.approx(0.5 * 10.2 + 5.0)
    # a gap longer than range_rate_max_gap_s: the derivative restarts (P only again)
    sp = f.update(TargetEstimate(20.2, 0.0, "depression"), 5.0, (3.0, 0.0), 0.0)
    assert f.range_rate_m_s is None and sp.forward_m_s == pytest.approx(0.5 * 10.2)
    # a change of range method restarts it too
    f.update(TargetEstimate(20.4, 0.0, "depression"), 5.1, (3.0, 0.0), 0.0)
    assert f.range_rate_m_s is not None
    f.update(TargetEstimate(25.0, 0.0, "box"), 5.2, (3.0, 0.0), 0.0)
    assert f.range_rate_m_s is None
    # the speed along the line of sight goes into the body frame along the bearing
    f.reset()
    sp = f.update(TargetEstimate(20.0, math.radians(90), "depression"))
    assert sp.right_m_s == pytest.approx(5.0) and sp.forward_m_s == pytest.approx(0.0, abs=1e-9)


def test_follow_config_rejects_bad_feed_forward_values():
    with pytest.raises(ValueError, match="target_speed_ff"):
        FollowConfig(target_speed_ff=math.nan)
    with pytest.raises(ValueError, match="range_rate_tau_s"):
        FollowConfig(range_rate_tau_s=-1.0)


def test_gimbal_feed_forward_is_low_passed_and_discounts_the_body_turn():
    cfg = GimbalConfig(kp_per_s=0.0, ki_per_s2=0.0, kff=1.0, ff_dt_s=0.05, ff_tau_s=0.2, max_rate_deg_s=1e3)
    ff = (math.atan(16 / 320) - 0.0) / 0.05  # forecast 16 px right of centre 0.05 s later
    g = GimbalController(cfg)
    first = g.update(centered(320, 240), centered(336, 240), INTR, GimbalState(0, 0), 0.05)
    assert first.yaw_rate_rad_s == pytest.approx(ff)  # the first sample is taken as it is
    # the forecast rate jumps to zero for one step: the filtered rate moves by dt / (tau + dt) only
    jolt = g.update(centered(320, 240), centered(320, 240), INTR, GimbalState(0, 0), 0.05)
    assert jolt.yaw_rate_rad_s == pytest.approx(ff * (1 - 0.05 / 0.25))
    # the body already turns at 0.1 rad/s: the (body-relative) gimbal needs that much less
    g.reset()
    sp = g.update(centered(320, 240), centered(336, 240), INTR, GimbalState(0, 0), 0.05, 0.1)
    assert sp.yaw_rate_rad_s == pytest.approx(ff - 0.1)
    assert sp.pitch_rate_rad_s == pytest.approx(0.0)


def test_logged_forecasts_reach_the_next_result():
    from companion.flight_records import forecast_count

    assert forecast_count(0.045, 30.0) == 4  # 1.35 frames -> the current frame + 2 + 1
    assert forecast_count(0.166, 30.0) == 7  # ~5 frames between results at the 166 ms profile
    assert forecast_count(0.0, 30.0) == 3 and forecast_count(math.nan, 30.0) == 3


@pytest.mark.parametrize(
    "section, key, value, words",
    [
        ("safety.limits", "max_speed_m_s", -5, "safety.limits.max_speed_m_s must be > 0"),
        ("safety.limits", "max_speed_m_s", ".inf", "must be finite"),
        ("safety.limits", "geofence_radius_m", 0, "geofence_radius_m must be > 0"),
        ("safety.limits", "altitude_min_m", 80, "must be below"),
        ("safety", "heartbeat_timeout_s", ".inf", "safety.heartbeat_timeout_s must be finite"),
        ("safety", "coast_s", -1, "safety.coast_s must be >= 0"),
        ("control.follow", "standoff_m", -3, "follow.standoff_m must be > 0"),
        ("control.gimbal", "max_rate_deg_s", ".nan", "NaN is not allowed"),
        ("control.gimbal", "kp_per_s", -1, "gimbal.kp_per_s must be >= 0"),
        ("tracking", "min_score", 2, "tracking.min_score must be in [0.0, 1.0]"),
    ],
)
def test_limits_and_gains_are_validated_at_load(section, key, value, words):
    """A negative speed limit used to turn a 3 m/s command into -5 m/s; inf timeouts were accepted."""
    from companion.config import CompanionConfig
    from pvtpp.config import ConfigError, load_config

    with pytest.raises(ConfigError) as exc:
        load_config(CompanionConfig, None, [f"{section}.{key}={value}"])
    assert words in str(exc.value)
