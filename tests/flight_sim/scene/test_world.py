import dataclasses
import math

import cv2
import numpy as np
import pytest

from companion.wire import Visibility
from flight_sim.scene.camera import CameraPose, look_at
from flight_sim.scene.chase import ChaseCamera
from flight_sim.scene.scenarios import CameraSpec, OccluderSpec, Scenario, get_scenario
from flight_sim.scene.targets import TargetPath, TargetSpec
from flight_sim.scene.world import World

F = 320.0 / math.tan(math.radians(40.0))


def parked(**kw) -> Scenario:
    """A 4 x 2 x 1.5 m red box parked at the origin facing north (starts after 1000 s)."""
    target = TargetSpec(
        kind="car", length_m=4.0, width_m=2.0, height_m=1.5, color_bgr=(30, 30, 220),
        path=TargetPath(type="straight", length_m=50.0, start_delay_s=1000.0, duration_s=1200.0),
    )  # fmt: skip
    base = Scenario(id="test-parked-v0", description="a parked car", target=target)
    return dataclasses.replace(base, **kw)


def test_target_at_known_pose_lands_at_expected_box():
    world = World(parked())
    gt = world.ground_truth(CameraPose(0.0, 0.0, -25.0, 0.0, -90.0, 0.0), 0.0, 7)
    # nadir camera: the roof (23.5 m away) is the widest part: east +-1 m, north +-2 m
    assert gt.frame_index == 7 and gt.visibility == Visibility.IN_VIEW
    assert gt.x_px == pytest.approx(320 - F / 23.5, abs=1e-6)
    assert gt.y_px == pytest.approx(240 - 2 * F / 23.5, abs=1e-6)
    assert gt.w_px == pytest.approx(2 * F / 23.5, abs=1e-6)
    assert gt.h_px == pytest.approx(4 * F / 23.5, abs=1e-6)
    # oblique, from 20 m behind (south) and 25 m up, looking at the origin
    pose = look_at((-20.0, 0.0, -25.0), (0.0, 0.0, 0.0))
    gt = world.ground_truth(pose, 0.0)
    corners = []
    for n in (-2, 2):
        for e in (-1, 1):
            for d in (0.0, -1.5):
                c = pose.world_to_optical @ (np.array([n, e, d]) - pose.position_ned_m)
                corners.append((F * c[0] / c[2] + 320, F * c[1] / c[2] + 240))
    corners = np.array(corners)
    assert gt.x_px == pytest.approx(corners[:, 0].min()) and gt.y_px == pytest.approx(corners[:, 1].min())
    assert gt.x_px + gt.w_px == pytest.approx(corners[:, 0].max())
    assert gt.y_px + gt.h_px == pytest.approx(corners[:, 1].max())


def test_rendered_target_is_where_the_ground_truth_says():
    world = World(parked())
    pose = look_at((-20.0, 0.0, -25.0), (0.0, 0.0, 0.0))
    img, gt = world.render(pose, 0.0)
    x0, y0 = round(gt.x_px), round(gt.y_px)
    x1, y1 = round(gt.x_px + gt.w_px), round(gt.y_px + gt.h_px)
    inside = img[y0 + 2 : y1 - 2, x0 + 2 : x1 - 2].reshape(-1, 3).astype(float)
    red = (inside[:, 2] > inside[:, 1] + 60).mean()
    assert red > 0.4  # mostly the red body (the rest is glass and wheels)
    ring = np.concatenate(
        [img[y0 - 12 : y0 - 4, x0:x1].reshape(-1, 3), img[y1 + 4 : y1 + 12, x0:x1].reshape(-1, 3)]
    )
    assert (ring[:, 2].astype(float) > ring[:, 1] + 60).mean() < 0.05


def test_out_of_view_and_clipped():
    world = World(parked())
    away = world.ground_truth(CameraPose(0.0, 0.0, -25.0, 0.0, -10.0, 180.0), 0.0)
    assert away.visibility == Visibility.OUT_OF_VIEW and away.visible_fraction == 0.0
    assert all(math.isnan(v) for v in (away.x_px, away.y_px, away.w_px, away.h_px))
    # turn until the target sits on the left edge: the box is clipped at x = 0 and the target is partial
    pose = look_at((-20.0, 0.0, -25.0), (0.0, 0.0, 0.0))
    seen = []
    for dyaw in np.arange(0.0, 90.0, 0.5):
        edge = dataclasses.replace(pose, yaw_deg=pose.yaw_deg + float(dyaw))
        gt = world.ground_truth(edge, 0.0)
        seen.append(gt.visibility)
        if gt.visibility == Visibility.PARTIAL and gt.visible_fraction < 0.6:
            break
    assert seen[0] == Visibility.IN_VIEW and Visibility.PARTIAL in seen
    uv = world.projected_extent(edge, 0.0)  # the unclipped extent
    assert uv[:, 0].min() < 0.0 and gt.x_px == 0.0
    assert gt.w_px == pytest.approx(uv[:, 0].max())
    assert 0.05 < gt.visible_fraction < 0.6
    # the visible share is about the share of the extent's width inside the image
    assert gt.visible_fraction == pytest.approx(gt.w_px / np.ptp(uv[:, 0]), abs=0.25)


def test_occluders_hide_the_target():
    pose = look_at((-20.0, 0.0, -25.0), (0.0, 0.0, 0.0))
    # a tall wall between camera and target (2 m in front of it, 10 m high, 20 m wide)
    wall = OccluderSpec(kind="building", north_m=-3.0, east_m=0.0, length_m=1.0, width_m=20.0, height_m=10.0)
    hidden = World(parked(occluders=(wall,))).ground_truth(pose, 0.0)
    assert hidden.visibility == Visibility.OUT_OF_VIEW and math.isnan(hidden.x_px)
    # half a wall: covers the target's west half
    half = OccluderSpec(kind="building", north_m=-3.0, east_m=-5.0, length_m=1.0, width_m=10.0, height_m=10.0)
    gt = World(parked(occluders=(half,))).ground_truth(pose, 0.0)
    assert gt.visibility == Visibility.PARTIAL and 0.3 < gt.visible_fraction < 0.7
    assert gt.w_px > 20  # the box stays the whole target's extent


def test_occlusion_scenario_has_partial_and_full_occlusion():
    world = World(get_scenario("follow-car-occlusion-v0"))
    chase = ChaseCamera(world)
    vis = [world.ground_truth(chase.pose(t), t).visibility for t in np.arange(0.0, 45.0, 0.2)]
    assert vis.count(Visibility.PARTIAL) >= 5
    assert vis.count(Visibility.OUT_OF_VIEW) >= 2
    assert vis.count(Visibility.IN_VIEW) > len(vis) / 2


def test_render_is_deterministic_and_seeded():
    sc = get_scenario("follow-car-v0")
    a, b, c = World(sc, seed=1), World(sc, seed=1), World(sc, seed=2)
    pose = ChaseCamera(a).pose(3.0)
    ia, ga = a.render(pose, 3.0)
    ib, gb = b.render(pose, 3.0)
    ic, gc = c.render(pose, 3.0)
    assert np.array_equal(ia, ib) and ga == gb
    assert not np.array_equal(ia, ic) and ga == gc  # the seed changes the ground, not the target
    # the noise differs from frame to frame
    i2, _ = a.render(pose, 3.0 + 1 / 30)
    assert not np.array_equal(ia, i2)
    a.step_to(12.0)
    assert a.target_state() == a.target_state(12.0)


def sharpness(img):
    return cv2.Laplacian(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), cv2.CV_64F).var()


def test_motion_blur_follows_camera_motion():
    sc = get_scenario("follow-car-v0")
    sc = dataclasses.replace(sc, camera=CameraSpec(noise_std=0.0, exposure_s=1 / 60))
    world = World(sc)
    pose = ChaseCamera(world).pose(2.0)
    still, _ = world.render(pose, 2.0)
    same, _ = world.render(pose, 2.0, cam_exposure_start=pose)
    panned, _ = world.render(
        pose, 2.0, cam_exposure_start=dataclasses.replace(pose, yaw_deg=pose.yaw_deg - 2.0)
    )
    assert np.array_equal(still, same)
    assert sharpness(panned) < 0.6 * sharpness(still)


def test_jpeg_artefacts_and_lighting_changes():
    sc = get_scenario("follow-car-v0")
    plain = World(dataclasses.replace(sc, camera=CameraSpec(noise_std=0.0)))
    jpeg = World(dataclasses.replace(sc, camera=CameraSpec(noise_std=0.0, jpeg_quality=30)))
    pose = ChaseCamera(plain).pose(1.0)
    a, _ = plain.render(pose, 1.0)
    b, _ = jpeg.render(pose, 1.0)
    diff = np.abs(a.astype(int) - b.astype(int))
    assert 0.5 < diff.mean() < 20
    gains = [plain.renderer.light_gains(t)[1] for t in np.arange(0, 40, 0.5)]
    assert np.ptp(gains) > 0.1
    dark_t = float(np.arange(0, 40, 0.5)[int(np.argmin(gains))])
    bright_t = float(np.arange(0, 40, 0.5)[int(np.argmax(gains))])
    p = dataclasses.replace(pose)
    assert plain.render(p, bright_t)[0].mean() > plain.render(p, dark_t)[0].mean() + 5


def test_sky_above_the_horizon():
    sc = dataclasses.replace(get_scenario("follow-car-v0"), camera=CameraSpec(noise_std=0.0))
    world = World(sc)
    img, gt = world.render(CameraPose(-30.0, 0.0, -25.0, 0.0, 5.0, 0.0), 0.0)  # looking slightly up
    top, bottom = img[:100], img[-20:]
    assert top.reshape(-1, 3).std(axis=0).max() < 1.0  # flat sky
    b, _, r = top[0, 0].astype(int)
    assert b > r + 40  # blue
    assert bottom.std() > 5  # ground below the horizon
    assert (
        gt.visibility == Visibility.OUT_OF_VIEW
    )  # the car is below the image (pitch up, target ahead-below)


def test_cloud_shadows_darken_patches_and_drift():
    from flight_sim.scene.scenarios import LightingSpec

    base = dataclasses.replace(get_scenario("follow-car-v0"), camera=CameraSpec(noise_std=0.0))
    flat = LightingSpec(gain_variation=0.0, tint_variation=0.0, cloud_shadow=0.0)
    cloudy = LightingSpec(
        gain_variation=0.0, tint_variation=0.0, cloud_shadow=0.5, cloud_drift_ne_m_s=(5.0, 0.0)
    )
    pose = CameraPose(0.0, 0.0, -150.0, 0.0, -90.0, 0.0)
    clear = World(dataclasses.replace(base, lighting=flat)).render(pose, 0.0)[0].astype(float)
    w = World(dataclasses.replace(base, lighting=cloudy))
    a = w.render(pose, 0.0)[0].astype(float)
    b = w.render(pose, 10.0)[0].astype(float)
    ratio_a = a.mean(axis=2) / np.maximum(clear.mean(axis=2), 1.0)
    assert ratio_a.max() > 0.97 and ratio_a.min() < 0.7  # sunlit and shadowed ground in one frame
    assert np.abs(a - b).mean() > 1.0  # the shadows moved with the drift
    with pytest.raises(ValueError, match="cloud_shadow"):
        LightingSpec(cloud_shadow=1.0)


def test_bad_times_and_poses_are_rejected():
    world = World(parked())
    pose = look_at((-20.0, 0.0, -25.0), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="finite"):
        world.render(pose, float("nan"))
    with pytest.raises(ValueError, match="finite"):
        world.step_to(float("inf"))
    with pytest.raises(ValueError, match="north_m"):
        CameraPose(float("nan"), 0.0, -25.0)
    with pytest.raises(ValueError, match="same point"):
        look_at((0.0, 0.0, -5.0), (0.0, 0.0, -5.0))


def test_capture_is_the_served_frame_stamped_on_the_step_grid():
    sc = get_scenario("follow-car-v0")
    world = World(sc)
    chase = ChaseCamera(world)
    t_ns = 1_033_333_333  # frame 31 at 300 Hz physics: not exactly 31 / 30 s
    pose, start = chase.pose(t_ns / 1e9), chase.pose(t_ns / 1e9 - 2 / 300)
    img, gt = world.capture(t_ns, 31, pose, start)
    assert world.t_s == t_ns / 1e9
    assert (gt.frame_index, gt.t_capture_ns) == (31, t_ns)
    ref_img, ref_gt = World(sc).render(pose, t_ns / 1e9, 31, start)
    assert img.tobytes() == ref_img.tobytes()
    assert dataclasses.replace(ref_gt, t_capture_ns=t_ns) == gt


def test_lap_reports_every_stage_of_the_frame_in_order():
    from flight_sim.scene.render import PASSES

    world = World(parked())
    pose = look_at((-20.0, 0.0, -25.0), (0.0, 0.0, 0.0))
    names: list[str] = []
    img, _ = world.render(pose, 0.5, 15, pose, lap=names.append)
    assert names == ["scene", *PASSES, "gt"]
    assert img.tobytes() == World(parked()).render(pose, 0.5, 15, pose)[0].tobytes()


def test_exposure_steps_on_the_physics_grid():
    assert CameraSpec(exposure_s=0.008).exposure_steps(300) == 2  # 2.4 steps: the shutter opens 2 steps early
    assert CameraSpec(exposure_s=0.0).exposure_steps(300) == 0
    assert CameraSpec(fps=30.0, exposure_s=1 / 30).exposure_steps(300) == 10
