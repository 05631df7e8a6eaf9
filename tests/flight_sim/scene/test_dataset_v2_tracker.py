"""``siamrpn-tiny-v2`` (fine-tuned on rendered flights) on held-out renders that ``siamrpn-tiny-v1`` fails.

The sequences are rendered here with the export's own set-up (``flight-sim dataset --routes
random-turns --targets car,person --seed 500000``, the held-out evaluation export of
docs/trackers.md; training used seeds from 1,000,000), 45 frames each.
"""

import numpy as np

import pvtpp
from flight_sim.scene.chase import ChaseCamera
from flight_sim.scene.dataset import _sequence_setup
from flight_sim.scene.scenarios import get_scenario
from flight_sim.scene.world import World
from pvtpp.types import Box

HELD_OUT_SEED = 500_000
FRAMES = 45
#: mean IoU over the 44 tracked frames: v1 drops below it on the turning car, v2 stays above
BOUND_CAR = 0.5
BOUND_PERSON = 0.6


def _sequence(index: int) -> tuple[list[np.ndarray], list[Box | None]]:
    sc, world_seed, start, chase_spec = _sequence_setup(
        get_scenario("follow-car-v1"), HELD_OUT_SEED, index, 150, "random-turns", ("car", "person")
    )
    world = World(sc, world_seed)
    chase = ChaseCamera(world, chase_spec)
    frames, boxes = [], []
    for i in range(FRAMES):
        t = start + i / sc.camera.fps
        img, gt = world.render(chase.pose(t), t, i, chase.pose(t - sc.camera.exposure_s))
        frames.append(img)
        boxes.append(Box(gt.x_px, gt.y_px, gt.w_px, gt.h_px) if np.isfinite(gt.x_px) else None)
    return frames, boxes


def _run(tracker_id: str, frames, boxes) -> tuple[float, float]:
    """Mean IoU and mean score over the frames after the first (the target in view in all)."""
    tracker = pvtpp.load_tracker(tracker_id)
    tracker.init(frames[0], boxes[0])
    outs = [tracker.track(f) for f in frames[1:]]
    ious = [o.box.iou(g) for o, g in zip(outs, boxes[1:]) if g is not None]
    return float(np.mean(ious)), float(np.mean([o.score for o in outs]))


def test_v2_keeps_a_turning_car_that_v1_loses():
    frames, boxes = _sequence(0)  # a car turning at a corner, with look-alikes about
    iou_v1, _ = _run("siamrpn-tiny-v1", frames, boxes)
    iou_v2, _ = _run("siamrpn-tiny-v2", frames, boxes)
    assert iou_v1 < BOUND_CAR < iou_v2, (iou_v1, iou_v2)


def test_v2_scores_a_person_above_the_companions_min_score():
    frames, boxes = _sequence(1)  # a person walking a corner, 8 m behind at 15 m, 50 deg lens
    _, score_v1 = _run("siamrpn-tiny-v1", frames, boxes)
    iou_v2, score_v2 = _run("siamrpn-tiny-v2", frames, boxes)
    # tracking.min_score is 0.2: v1 cannot start a track on a person, v2 can and holds it
    assert score_v1 < 0.2 < score_v2 and iou_v2 > BOUND_PERSON, (score_v1, score_v2, iou_v2)
