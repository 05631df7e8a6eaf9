import math

import numpy as np
import pytest

from flight_sim.scene.targets import TargetPath, TargetSpec, Trajectory, body_parts
from pvtpp.config import ConfigError


def test_straight_path_accelerates_then_cruises():
    tr = Trajectory(
        TargetPath(type="straight", length_m=500, speed_m_s=8.0, accel_m_s2=2.5, heading_deg=90.0)
    )
    s = tr.state(10.0)
    # 8 m/s reached after 3.2 s: distance = 8 * 10 - 8^2 / (2 * 2.5)
    assert s.east_m == pytest.approx(67.2, abs=0.1)
    assert abs(s.north_m) < 1e-6
    assert s.speed_m_s == pytest.approx(8.0)
    assert s.heading_deg == pytest.approx(90.0)
    assert tr.state(1.0).speed_m_s == pytest.approx(2.5, abs=0.02)


def test_mission_waypoints_from_dict():
    path = TargetPath.from_dict(
        {"type": "waypoints", "points_ne_m": [[0, 0], [80, 0], [120, 40]], "speed_m_s": 8}
    )
    assert path.points_ne_m == ((0.0, 0.0), (80.0, 0.0), (120.0, 40.0))
    tr = Trajectory(path)
    assert tr.length_m == pytest.approx(80 + math.hypot(40, 40), rel=0.02)
    end = tr.state(200.0)
    assert (end.north_m, end.east_m) == pytest.approx((120.0, 40.0), abs=0.05)
    assert end.speed_m_s == 0.0
    assert tr.state(15.0).heading_deg == pytest.approx(45.0, abs=0.5)
    speeds = [tr.state(t).speed_m_s for t in np.arange(0, 30, 0.1)]
    assert max(speeds) <= 8.0 + 1e-9


@pytest.mark.parametrize(
    "data, match",
    [
        ({"type": "waypoints", "points": [[0, 0], [1, 1]]}, "unknown key"),
        ({"type": "zigzag"}, "must be one of"),
        ({"type": "waypoints", "points_ne_m": [[0, 0]]}, "at least 2 points"),
        ({"type": "straight", "speed_m_s": "fast"}, "speed_m_s"),
        ({"type": "straight", "speed_m_s": float("nan")}, "NaN"),
        ({"type": "straight", "speed_m_s": -1}, "must be > 0"),
    ],
)
def test_bad_path_specs_are_named(data, match):
    with pytest.raises(ConfigError, match=match):
        TargetPath.from_dict(data, source="mission.yaml")


def test_uturn_comes_back_on_the_left():
    tr = Trajectory(TargetPath(type="uturn", length_m=100, turn_radius_m=10, speed_m_s=6.0, turn_left=True))
    end = tr.state(200.0)
    assert end.heading_deg == pytest.approx(180.0, abs=0.5) or end.heading_deg == pytest.approx(
        -180.0, abs=0.5
    )
    assert end.north_m == pytest.approx(0.0, abs=0.1)
    assert end.east_m == pytest.approx(-20.0, abs=0.1)  # left of north is west
    right = Trajectory(
        TargetPath(type="uturn", length_m=100, turn_radius_m=10, speed_m_s=6.0, turn_left=False)
    )
    assert right.state(200.0).east_m == pytest.approx(20.0, abs=0.1)


def test_scurve_oscillates_across_its_heading():
    tr = Trajectory(TargetPath(type="scurve", length_m=400, amplitude_m=15, wavelength_m=100, speed_m_s=8))
    east = np.array([tr.state(t).east_m for t in np.arange(0, 50, 0.5)])
    assert east.max() == pytest.approx(15.0, abs=0.5)
    assert east.min() == pytest.approx(-15.0, abs=0.5)


def test_stop_and_go_stops_and_pulls_away_within_the_acceleration_limit():
    p = TargetPath(
        type="straight",
        length_m=600,
        speed_m_s=10,
        accel_m_s2=4.5,
        decel_m_s2=6,
        stop_every_s=6,
        stop_duration_s=3,
    )
    tr = Trajectory(p)
    t = np.arange(0, 40, 0.01)
    v = np.array([tr.state(x).speed_m_s for x in t])
    stopped = v < 1e-9
    assert stopped[200:].mean() > 0.15  # several stops of 3 s
    assert v.max() == pytest.approx(10.0)
    acc = np.diff(v) / 0.01
    assert acc.max() <= 4.5 + 1e-6 and acc.min() >= -6.0 - 1e-6
    assert acc.max() > 4.4  # a sudden, hard acceleration really happens


def test_random_manoeuvres_are_seeded():
    a = Trajectory(TargetPath(type="random", seed=3, duration_s=60))
    b = Trajectory(TargetPath(type="random", seed=3, duration_s=60))
    c = Trajectory(TargetPath(type="random", seed=4, duration_s=60))
    assert a.state(30.0) == b.state(30.0)
    assert a.state(30.0) != c.state(30.0)
    v = np.array([a.state(t).speed_m_s for t in np.arange(0, 60, 0.1)])
    assert v.std() > 1.0  # speed really changes
    h = np.unwrap(np.radians([a.state(t).heading_deg for t in np.arange(0, 60, 0.1)]))
    assert np.ptp(h) > math.radians(30)  # and it turns


def test_state_is_a_pure_function_of_time():
    tr = Trajectory(TargetPath(type="scurve"))
    first = tr.state(7.3)
    tr.state(50.0)
    tr.state(0.1)
    assert tr.state(7.3) == first
    with pytest.raises(ValueError, match="finite"):
        tr.state(float("nan"))


def test_target_spec_validation():
    with pytest.raises(ValueError, match=r"TargetSpec\.length_m must be > 0, got 0\.0"):
        TargetSpec(length_m=0.0)
    with pytest.raises(ConfigError, match="color_bgr"):
        TargetSpec.from_dict({"color_bgr": [1, 2]})


@pytest.mark.parametrize("kind", ["car", "person"])
def test_body_parts_stay_inside_the_extent(kind):
    spec = TargetSpec(kind=kind, length_m=0.4 if kind == "person" else 4.5, width_m=0.6, height_m=1.7)
    for d in np.linspace(0.0, 3.0, 13):
        for (x0, x1, y0, y1, z0, z1), _ in body_parts(spec, float(d)):
            assert -spec.length_m / 2 - 1e-9 <= x0 < x1 <= spec.length_m / 2 + 1e-9
            assert -spec.width_m / 2 - 1e-9 <= y0 < y1 <= spec.width_m / 2 + 1e-9
            assert -spec.height_m - 1e-9 <= z0 < z1 <= 1e-9
    moving = [body_parts(spec, d)[0][0] for d in (0.0, 0.35, 0.7)]
    if kind == "person":
        assert moving[0] != moving[1]  # the legs swing as the person walks
    else:
        assert moving[0] == moving[1]
