"""The geofence: measured from home (or the origin, or a configured lat/lon); a breach holds,
says so with a STATUSTEXT and stops following until a new track command (real pymavlink loopback)."""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

from companion.config import CompanionConfig
from companion.safety import Geofence, LimitConfig
from pvtpp.config import ConfigError, from_dict
from tests.companion.doubles import FakeAutopilot
from tests.companion.harness import make_rig, wait_for

m = mavutil.mavlink


def test_home_is_the_centre_from_global_or_local_home_and_the_origin_stands_in_until_then():
    fence = Geofence(LimitConfig(geofence_radius_m=50.0))
    lat, lon = FakeAutopilot.latlon(130.0, 0.0)
    hlat, hlon = FakeAutopilot.latlon(100.0, 0.0)
    # no home yet: the local origin
    c = fence.check(130.0, 0.0, lat, lon)
    assert c.centre == "origin" and c.distance_m == pytest.approx(130.0) and c.outside
    # home from HOME_POSITION's latitude/longitude (ArduPilot: local x = y = 0)
    c = fence.check(
        130.0, 0.0, lat, lon, home_north_m=0.0, home_east_m=0.0, home_lat_deg=hlat, home_lon_deg=hlon
    )
    assert c.centre == "home" and c.distance_m == pytest.approx(30.0, abs=0.05) and not c.outside
    # home from its local x/y when there is no global position
    c = fence.check(130.0, -40.0, home_north_m=100.0, home_east_m=0.0)
    assert c.centre == "home" and c.distance_m == pytest.approx(50.0) and c.outside
    assert (c.north_m, c.east_m) == (30.0, -40.0)


def test_origin_and_latlon_centres():
    assert Geofence(LimitConfig(geofence_centre="origin")).check(
        3.0, 4.0, home_north_m=3.0, home_east_m=4.0
    ).distance_m == pytest.approx(5.0)
    clat, clon = FakeAutopilot.latlon(0.0, 200.0)
    fence = Geofence(
        LimitConfig(
            geofence_radius_m=100.0,
            geofence_centre="latlon",
            geofence_centre_lat_deg=clat,
            geofence_centre_lon_deg=clon,
        )
    )
    lat, lon = FakeAutopilot.latlon(0.0, 120.0)
    c = fence.check(0.0, 120.0, lat, lon)
    assert c.centre == "fence centre" and c.distance_m == pytest.approx(80.0, abs=0.05) and not c.outside
    assert c.east_m == pytest.approx(-80.0, abs=0.05)
    assert fence.check(0.0, 120.0) is None  # no global position: cannot be checked


def test_geofence_config_is_validated_with_the_dotted_key():
    with pytest.raises(ConfigError, match="geofence_centre_lat_deg"):
        from_dict(CompanionConfig, {"safety": {"limits": {"geofence_centre": "latlon"}}})
    with pytest.raises(ConfigError, match="geofence_radius_m"):
        from_dict(CompanionConfig, {"safety": {"limits": {"geofence_radius_m": -5}}})
    with pytest.raises(ConfigError, match="geofence_centre"):
        from_dict(CompanionConfig, {"safety": {"limits": {"geofence_centre": "pole"}}})
    cfg = from_dict(CompanionConfig, {"safety": {"limits": {"geofence_radius_m": 400.0}}})
    assert cfg.safety.limits.geofence_radius_m == 400.0 and cfg.safety.limits.geofence_centre == "home"


def _velocities(rig, t0):
    return [
        (msg.vx, msg.vy, msg.vz, msg.yaw_rate)
        for t, msg in rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED")
        if t >= t0
    ]


def test_breach_holds_reports_and_stops_following_until_a_new_track():
    cfg = CompanionConfig()
    cfg.safety.limits.geofence_radius_m = 50.0
    cfg.control.follow.standoff_m = 5.0  # the synthetic target reads as far away: the follower drives
    with make_rig(47211, 47212, config=cfg) as rig:
        ap = rig.autopilot
        ap.north_m = 130.0  # 130 m from the origin, 30 m from home: inside a 50 m fence around home
        rig.step(n=5)
        ap.home_position(100.0, 0.0, local_xy=False)  # ArduPilot style: global home only
        assert wait_for(rig, lambda: math.isfinite(rig.companion.vehicle.state.home_lat_deg), max_steps=50)
        requests = [
            msg
            for _, msg in ap.of_type("COMMAND_LONG")
            if msg.command == m.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == m.MAVLINK_MSG_ID_HOME_POSITION
        ]
        assert len(requests) == 1, "HOME_POSITION is requested once at the first heartbeat"
        now = rig.clock.now_s()
        assert rig.companion.request_track(rig.camera_src.true_box(now), now)
        rig.step(n=100)
        following = _velocities(rig, now + 0.5)
        assert following and max(math.hypot(v[0], v[1]) for v in following) > 0.5, following[-3:]
        assert rig.companion.stats.geofence_breaches == 0

        ap.north_m = 155.0  # 55 m from home
        t_breach = rig.clock.now_s()
        rig.step(n=100)
        texts = [msg.text for _, msg in rig.gcs_of_type("STATUSTEXT")]
        assert any("geofence: 55 m from home, holding" in t for t in texts), texts
        assert rig.companion.stats.geofence_breaches == 1 and rig.companion.fence_hold
        held = _velocities(rig, t_breach + 0.5)  # the rig's telemetry comes at 2 Hz: one report later
        assert len(held) >= 5 and all(v == (0.0, 0.0, 0.0, 0.0) for v in held), held
        n_gimbal = len(ap.of_type("GIMBAL_MANAGER_SET_PITCHYAW"))
        assert rig.companion.supervisor.state.value == "ACTIVE"  # still tracking in the image

        ap.north_m = 130.0  # back inside (the pilot flew it back): still holding, no auto-resume
        t_back = rig.clock.now_s()
        rig.step(n=100)
        assert all(v == (0.0, 0.0, 0.0, 0.0) for v in _velocities(rig, t_back))
        assert len(ap.of_type("GIMBAL_MANAGER_SET_PITCHYAW")) > n_gimbal + 15  # the gimbal kept tracking
        assert rig.companion.stats.geofence_breaches == 1

        now = rig.clock.now_s()  # a new track command inside the fence: following again
        assert rig.companion.request_track(rig.camera_src.true_box(now), now)
        rig.step(n=100)
        assert max(math.hypot(v[0], v[1]) for v in _velocities(rig, now + 0.3)) > 0.5
        assert not rig.companion.fence_hold


def test_without_home_the_fence_is_measured_from_the_origin():
    cfg = CompanionConfig()
    cfg.safety.limits.geofence_radius_m = 50.0
    with make_rig(47213, 47214, config=cfg) as rig:
        rig.autopilot.north_m = 60.0
        rig.step(n=5)
        now = rig.clock.now_s()
        assert rig.companion.request_track(rig.camera_src.true_box(now), now)
        rig.step(n=30)
        texts = [msg.text for _, msg in rig.gcs_of_type("STATUSTEXT")]
        assert any("geofence: 60 m from origin, holding" in t for t in texts), texts
        assert all(v == (0.0, 0.0, 0.0, 0.0) for v in _velocities(rig, now))


def test_limiter_takes_the_outward_speed_off_relative_to_the_fence_centre():
    from companion.control import VelocitySetpoint
    from companion.safety import FenceCheck, Limiter, VehicleKinematics

    lim = Limiter(LimitConfig(geofence_radius_m=50.0, max_accel_m_s2=1e9))
    kin = VehicleKinematics(10.0, 0.0, -20.0, 0.0)  # 10 m from the origin, heading north
    at_fence = FenceCheck(50.0, 0.0, 50.0, 50.0, "home")  # ... but 50 m north of home
    out = lim.apply(VelocitySetpoint(3.0, 1.0, 0.0, 0.0), kin, 0.05, at_fence)
    assert out.forward_m_s == pytest.approx(0.0, abs=1e-9) and out.right_m_s == pytest.approx(1.0)
    free = Limiter(LimitConfig(geofence_radius_m=50.0, max_accel_m_s2=1e9)).apply(
        VelocitySetpoint(3.0, 1.0, 0.0, 0.0), kin, 0.05
    )
    assert free.forward_m_s == pytest.approx(3.0)  # measured from the origin it is well inside
