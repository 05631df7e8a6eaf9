"""The renderer's fast paths draw exactly the frames of the reference path.

The digests below were recorded from the renderer before its speed work (main at d060a20): every
cached lookup table, vectorised body pass and skipped recomputation must leave every pixel and every
ground-truth byte as it was (lockstep flights and the demo's numbers depend on it).
"""

from __future__ import annotations

import hashlib
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pytest

from flight_sim.scene.camera import CameraPose
from flight_sim.scene.chase import ChaseCamera, ChaseSpec
from flight_sim.scene.scenarios import get_scenario
from flight_sim.scene.world import World
from flight_sim.timebase import choose_rates

# (scenario, frame indices on serve's 30 fps grid, chase altitude in metres)
CASES = (
    ("follow-car-v1", (0, 1, 45, 300), 25.0),
    ("follow-car-v1", (12, 200), 90.0),  # higher: the texture is minified (full-resolution warp)
    ("follow-car-occlusion-v0", (30, 150, 240), 25.0),
    ("follow-car-trees-v0", (60, 180), 12.0),
    ("follow-person-v0", (5, 90), 8.0),
    ("follow-car-random-v0", (20, 130), 25.0),  # JPEG round trip
)


def frames_digest(scenario_id: str, frames: tuple[int, ...], altitude_m: float, pool=None) -> str:
    """SHA-256 over the images and packed ground truths of ``frames`` captured as serve does
    (``pool``: the ground pass on its thread, as serve renders)."""
    world = World(get_scenario(scenario_id))
    chase = ChaseCamera(world, ChaseSpec(altitude_m=altitude_m, seed=world.seed))
    tb = choose_rates(int(world.fps))
    blur = world.scenario.camera.exposure_steps(tb.physics_hz)
    h = hashlib.sha256()
    for f in frames:
        step = tb.frame_step(f)
        start = chase.pose(tb.t_ns(step - blur) / 1e9) if step - blur >= 0 else None
        img, gt = world.capture(tb.t_ns(step), f, chase.pose(tb.t_ns(step) / 1e9), start, pool=pool)
        h.update(np.ascontiguousarray(img).tobytes())
        h.update(gt.pack())
    return h.hexdigest()


def test_sky_and_horizon_frame_is_exact():
    """A level camera: half sky, the horizon across the image, the ground far away."""
    world = World(get_scenario("follow-car-v0"))
    img, gt = world.capture(1_000_000_000, 30, CameraPose(-30.0, 0.0, -20.0, 3.0, -4.0, 10.0))
    digest = hashlib.sha256(img.tobytes() + gt.pack()).hexdigest()
    assert digest == GOLDEN["horizon"]


@pytest.mark.parametrize("case", range(len(CASES)))
def test_frames_match_the_reference_renderer(case):
    sid, frames, alt = CASES[case]
    assert frames_digest(sid, frames, alt) == GOLDEN[case]


@pytest.mark.parametrize("case", range(len(CASES)))
def test_the_overlapped_render_draws_the_reference_frames(case):
    """serve draws the ground on a second thread while it places the bodies and computes the
    ground truth: every byte as the serial path's."""
    sid, frames, alt = CASES[case]
    with ThreadPoolExecutor(max_workers=1) as pool:
        assert frames_digest(sid, frames, alt, pool) == GOLDEN[case]


def test_the_overlapped_render_of_the_horizon_frame_is_exact():
    world = World(get_scenario("follow-car-v0"))
    with ThreadPoolExecutor(max_workers=1) as pool:
        img, gt = world.capture(1_000_000_000, 30, CameraPose(-30.0, 0.0, -20.0, 3.0, -4.0, 10.0), pool=pool)
    assert hashlib.sha256(img.tobytes() + gt.pack()).hexdigest() == GOLDEN["horizon"]


def test_frames_do_not_depend_on_opencv_threads():
    """serve may render with one OpenCV thread or several: the same pixels either way."""
    before = cv2.getNumThreads()
    try:
        cv2.setNumThreads(1)
        one = frames_digest("follow-car-v1", (0, 45), 25.0)
        cv2.setNumThreads(2)
        two = frames_digest("follow-car-v1", (0, 45), 25.0)
    finally:
        cv2.setNumThreads(before)
    assert one == two == GOLDEN["threads"]


GOLDEN = {
    0: "783408696f576a207231f886f6489ad605a2934156ef229f2d26b911a2c2ffcb",
    1: "ffe1b2812e63dac2c415fd827702bc4c70d93dbe349455e09bd7a8fb1bc6808d",
    2: "ea23cf3d27c1f18927778f09480bf62117a6070886c82bd3af9816d8a65db2d3",
    3: "9cc0354cbe17d2b46caa8841df497633a6c53eebeddc2f49e1d575f7f4338d05",
    4: "20a788b579bbd04f2d7c7bddee4457cc836fc7585b444c92f92f5716852ebe43",
    5: "33afad5c7b254bab868397fe63c86a03d73d5e131992318d9e68fbfc45afddaa",
    "horizon": "cbbb3993b0fb3046b634bc603e6180cfa45244e7a395c41973a741777dc825a6",
    "threads": "54ec3c8f3d401dc32bfdb05007191660b187a919f4f46fe4d2a7c5760ed8cc82",
}


def test_the_half_resolution_ground_is_optional_and_changes_only_the_ground():
    """``half_res_ground`` (off by default) draws other pixels, the same scene: the ground truth is
    the reference's byte for byte and the images differ by a few grey levels on average (the detail's fine grain, smoothed)."""
    sc = get_scenario("follow-car-v1")
    ref, fast = World(sc), World(sc, half_res_ground=True)
    chase = ChaseCamera(ref, ChaseSpec(altitude_m=25.0, seed=ref.seed))
    tb = choose_rates(int(ref.fps))
    for f in (0, 45, 300):
        step = tb.frame_step(f)
        pose = chase.pose(tb.t_ns(step) / 1e9)
        img_ref, gt_ref = ref.capture(tb.t_ns(step), f, pose)
        img_fast, gt_fast = fast.capture(tb.t_ns(step), f, pose)
        assert gt_fast.pack() == gt_ref.pack()
        diff = np.abs(img_fast.astype(np.int16) - img_ref.astype(np.int16))
        assert diff.any()  # the option does change pixels (so it is not the default)
        assert float(diff.mean()) < 6.0, float(diff.mean())  # measured 3.4-4.5 (the fine grain smoothed)
    assert frames_digest("follow-car-v1", (0, 1, 45, 300), 25.0) == GOLDEN[0]  # the default is untouched
