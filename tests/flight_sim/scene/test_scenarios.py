"""Conformance check over every registered scenario, plus registry and override behaviour."""

import dataclasses
import math

import numpy as np
import pytest

from companion.wire import GroundTruth, Visibility
from flight_sim.scene.camera import camera_pose_from_gimbal
from flight_sim.scene.scenarios import SCENARIOS, Scenario, get_scenario, list_scenarios
from flight_sim.scene.targets import TargetPath
from flight_sim.scene.world import World
from pvtpp.config import ConfigError
from pvtpp.registry import UnknownEntryError

REQUIRED = {
    "follow-car-v0",
    "follow-car-scurve-v0",
    "follow-car-uturn-v0",
    "follow-car-stopgo-v0",
    "follow-person-v0",
    "follow-car-occlusion-v0",
}

#: scenarios that start closer than the library's 20 m behind / 25 m up: (altitude, behind)
CLOSE_START = {"follow-person-v1": (15.0, 8.0)}


def test_library_has_the_required_scenarios():
    assert set(SCENARIOS.ids()) >= REQUIRED
    assert any(sc.distractors for sc in list_scenarios())
    assert any(sc.occluders for sc in list_scenarios())


def test_unknown_scenario_lists_known_ids():
    with pytest.raises(UnknownEntryError) as exc:
        get_scenario("follow-cat-v0")
    msg = str(exc.value)
    assert "follow-car-v0" in msg and "follow-person-v0" in msg
    assert isinstance(exc.value, KeyError)


def test_bare_name_picks_highest_version():
    assert get_scenario("follow-car").id == "follow-car-v1"
    assert get_scenario("follow-car-v0").gimbal_shake.rms_deg == 0.0  # v0 stays the ideal gimbal


def test_gimbal_shake_spec_overrides_and_checks():
    sc = get_scenario("follow-car-v0")
    b = sc.override({"gimbal_shake": {"rms_deg": 0.5}})
    assert b.gimbal_shake.rms_deg == 0.5 and b.gimbal_shake.freq_hz == sc.gimbal_shake.freq_hz
    with pytest.raises(ConfigError, match="gimbal_shake.rms"):
        sc.override({"gimbal_shake": {"rms": 0.5}})
    with pytest.raises(ConfigError, match="rms_deg must be in"):
        sc.override({"gimbal_shake": {"rms_deg": 9.0}})
    with pytest.raises(ConfigError, match="freq_hz"):
        sc.override({"gimbal_shake": {"freq_hz": -1.0}})


def start_pose(sc: Scenario):
    return camera_pose_from_gimbal(
        sc.vehicle_start_ned_m, 0.0, 0.0, sc.vehicle_start_yaw_deg, 0.0, sc.gimbal_start_pitch_deg, 0.0
    )


@pytest.mark.parametrize("sid", SCENARIOS.ids())
def test_scenario_conformance(sid):
    sc = get_scenario(sid)
    assert sc.id == sid and sc.description
    assert sc == Scenario.from_dict(sc.to_dict())  # round-trips through the config loader
    # vehicle ~25 m up, ~20 m behind the target (a filmed person: 8 m behind, 15 m up), gimbal looking at it
    altitude_m, behind_m = CLOSE_START.get(sid, (25.0, 20.0))
    world = World(sc)
    t0 = world.target_state(0.0)
    v = np.array(sc.vehicle_start_ned_m)
    assert v[2] == pytest.approx(-altitude_m, abs=altitude_m / 5)
    assert math.hypot(t0.north_m - v[0], t0.east_m - v[1]) == pytest.approx(behind_m, abs=behind_m / 4)
    pose = start_pose(sc)
    img, gt = world.render(pose, 0.0, 0)
    assert isinstance(gt, GroundTruth)
    assert gt.visibility == Visibility.IN_VIEW and gt.visible_fraction == pytest.approx(1.0)
    cx, cy = gt.x_px + gt.w_px / 2, gt.y_px + gt.h_px / 2
    assert abs(cx - 320) < 40 and abs(cy - 240) < 40
    assert img.shape == (sc.camera.height_px, sc.camera.width_px, 3) and img.dtype == np.uint8
    assert img.std() > 10  # a textured scene, not a flat fill
    # ground truth round-trips through the wire format
    assert GroundTruth.unpack(gt.pack()) == gt
    # the target moves, and stays within its trajectory's time
    assert world.target_state(5.0).speed_m_s > 0.5
    assert world.target.duration_s >= sc.duration_s
    # deterministic: a second world with the same seed renders the same bytes
    img2, gt2 = World(sc).render(pose, 0.0, 0)
    assert gt2 == gt and np.array_equal(img2, img)


def test_override_with_replace_and_mapping():
    sc = get_scenario("follow-car-v0")
    path = TargetPath.from_dict(
        {"type": "waypoints", "points_ne_m": [[0, 0], [80, 0], [120, 40]], "speed_m_s": 8}
    )
    a = dataclasses.replace(sc, target=dataclasses.replace(sc.target, path=path))
    b = sc.override(
        {
            "target": {
                "path": {"type": "waypoints", "points_ne_m": [[0, 0], [80, 0], [120, 40]], "speed_m_s": 8}
            }
        }
    )
    assert a == b
    assert b.target.path.type == "waypoints" and b.target.color_bgr == sc.target.color_bgr
    assert World(b).target_state(100.0).east_m == pytest.approx(40.0, abs=0.1)
    c = sc.override({"camera": {"hfov_deg": 60.0}, "seed": 9})
    assert c.camera.hfov_deg == 60.0 and c.camera.width_px == 640 and c.seed == 9
    with pytest.raises(ConfigError, match="camera.hfovv_deg"):
        sc.override({"camera": {"hfovv_deg": 60.0}})
    with pytest.raises(ConfigError, match="exposure_s"):
        sc.override({"camera": {"exposure_s": 0.5}})


def test_scenario_rejects_a_path_shorter_than_the_run():
    sc = get_scenario("follow-car-v0")
    with pytest.raises(ConfigError, match="shorter than"):
        sc.override({"duration_s": 400.0})
    with pytest.raises(ConfigError, match="below the ground"):
        sc.override({"vehicle_start_ned_m": [0.0, 0.0, 5.0]})


@pytest.mark.parametrize("sid", SCENARIOS.ids())
def test_chase_ground_truth_over_the_whole_run(sid):
    """Over the scenario's duration, from the scripted chase camera, the ground truth stays sane."""
    from flight_sim.scene.chase import ChaseCamera

    sc = get_scenario(sid)
    world = World(sc)
    chase = ChaseCamera(world)
    seen = 0
    times = np.arange(0.0, sc.duration_s, 0.25)
    for t in times:
        gt = world.ground_truth(chase.pose(float(t)), float(t))
        if gt.visibility == Visibility.OUT_OF_VIEW:
            assert math.isnan(gt.x_px) and gt.visible_fraction == 0.0
            continue
        seen += 1
        assert gt.x_px >= 0.0 and gt.x_px + gt.w_px <= 640.0 + 1e-6 and gt.w_px > 0
        assert gt.y_px >= 0.0 and gt.y_px + gt.h_px <= 480.0 + 1e-6 and gt.h_px > 0
        assert 0.0 < gt.visible_fraction <= 1.0
    assert seen / len(times) >= (0.75 if sc.occluders else 0.98)
