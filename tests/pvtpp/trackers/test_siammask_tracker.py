"""The SiamMask tracker (``siammask-r50-v1``): refusal without weights, conformance on random weights
loaded strictly from a file, pysot's mask-to-frame warp and mask-to-polygon rule on hand-worked
cases, and PVT++'s visual predictors fed its neck features."""

import math

import numpy as np
import pytest
import torch

import pvtpp
from pvtpp.bench.latency import resolve_profile
from pvtpp.models.siammask import SIAMMASK_R50_L3, SiamMask
from pvtpp.registries import TRACKERS
from pvtpp.trackers import load_tracker
from pvtpp.trackers.conformance import check_tracker, default_sequence
from pvtpp.trackers.siammask import (
    CheckpointRequiredError,
    SiamMaskTracker,
    mask_box,
    mask_in_frame,
    mask_polygon,
)
from pvtpp.trackers.siamrpn import SearchRecord
from pvtpp.types import PredictionSource, TrackResult
from tests.pvtpp.torch_threads import one_torch_thread  # noqa: F401  (autouse)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """A pysot-layout file of random (seeded default-init) SiamMask weights."""
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("siammask") / "siammask_r50_l3.pth"
    torch.save({"state_dict": SiamMask().state_dict()}, path)
    return path


@pytest.fixture(scope="module")
def seq():
    return default_sequence(n_frames=4)


def test_refuses_clearly_without_a_checkpoint():
    with pytest.raises(CheckpointRequiredError, match=r"siammask-r50-v1 needs checkpoint=FILE"):
        load_tracker("siammask-r50-v1")
    assert TRACKERS.resolve("siammask-r50").id == "siammask-r50-v1"


def test_conformance_with_weights_from_a_file(weights, seq):
    check_tracker(lambda: load_tracker("siammask-r50-v1", checkpoint=weights), *seq)


def test_rpn_box_is_pysots_bbox_and_mask_box_its_polygons_bounds(weights, seq):
    frames, boxes = seq
    rpn = load_tracker("siammask-r50-v1", checkpoint=weights)
    masked = load_tracker("siammask-r50-v1", checkpoint=weights, box_from="mask")
    assert rpn.config.track == SIAMMASK_R50_L3.track and rpn.config.track.penalty_k == 0.1
    for t in (rpn, masked):
        t.init(frames[0], boxes[0])
    for frame in frames[1:]:
        a, b = rpn.track(frame), masked.track(frame)
        assert rpn.last_mask.box == b.box  # same search, same mask: only the returned box differs
        assert b.box == masked.last_mask.box and b.unclipped_box is None
        assert a.score == b.score
        assert np.array_equal(rpn.last_mask.polygon_px, masked.last_mask.polygon_px)  # same state
        assert rpn.last_mask.mask.shape == frame.shape[:2]
        assert b.box.x_px >= 0 and b.box.x_px + b.box.w_px <= frame.shape[1]  # clipped to the frame
    with pytest.raises(ValueError, match="box_from"):
        SiamMaskTracker(SiamMask(), box_from="polygon")


def test_mask_in_frame_is_pysots_crop_back():
    """A search of side 255 (s = 1) at centre (157.5, 127.5): crop corner (30, 0); cell (4, 4) is the
    crop's corner, so the 127 px mask covers x = a * (u + 30) with pysot's a = (W - 1) / W (W = 200):
    mask column u ~ frame column 0.995 (u + 30); a mask of ones is above 0.5 on columns 30..155."""
    search = SearchRecord(0, 157.5, 127.5, 255, 255, 25)
    ones = np.ones((127, 127), np.float32)
    warped = mask_in_frame(ones, search, 4, 4, SIAMMASK_R50_L3, (300, 200))
    cols = np.flatnonzero(warped[60] > 0.5)
    assert (cols[0], cols[-1]) == (30, 155)
    rows = np.flatnonzero(warped[:, 60] > 0.5)  # y: b = 299 / 300, corner 0: rows 0 .. 126
    assert (rows[0], rows[-1]) == (0, 126)
    # one cell to the right moves the window by stride * s = 8 px
    moved = mask_in_frame(ones, search, 4, 5, SIAMMASK_R50_L3, (300, 200))
    cols = np.flatnonzero(moved[60] > 0.5)
    assert (cols[0], cols[-1]) == (38, 163)
    # a search of side 510 px (s = 2) with its corner at 0: a = 599 / 300, the mask of ones is above
    # 0.5 up to x < a * 126.5 = 252.6
    wide = mask_in_frame(ones, SearchRecord(0, 255.0, 255.0, 510, 255, 25), 4, 4, SIAMMASK_R50_L3, (600, 600))
    cols = np.flatnonzero(wide[100] > 0.5)
    assert (cols[0], cols[-1]) == (0, 252)


def test_mask_polygon_is_the_largest_contours_min_area_rect():
    mask = np.zeros((100, 120), np.float32)
    mask[20:40, 10:60] = 0.9  # 50 x 20: the largest
    mask[70:80, 90:100] = 0.9  # 10 x 10 (area 81 in contour terms): smaller
    poly = mask_polygon(mask, 0.15, 100.0)
    assert poly.shape == (4, 2)
    assert (poly[:, 0].min(), poly[:, 0].max(), poly[:, 1].min(), poly[:, 1].max()) == (10, 59, 20, 39)
    box = mask_box(poly, (100, 120))
    assert (box.x_px, box.y_px, box.w_px, box.h_px) == (10, 20, 49, 19)
    # below the threshold, or a contour of area <= 100: no polygon (pysot falls back to its box)
    assert mask_polygon(mask * 0.1, 0.15, 100.0) is None
    small = np.zeros((50, 50), np.float32)
    small[10:21, 10:21] = 1.0  # contour area 10 x 10 = 100: not > 100
    assert mask_polygon(small, 0.15, 100.0) is None
    small[10:22, 10:22] = 1.0
    assert mask_polygon(small, 0.15, 100.0) is not None
    # a rotated bar: the rectangle follows it, its bounds enclose it
    bar = np.zeros((200, 200), np.uint8)
    import cv2

    cv2.fillPoly(bar, [np.array([[50, 60], [150, 160], [160, 150], [60, 50]], np.int32)], 1)
    poly = mask_polygon(bar.astype(np.float32), 0.15, 100.0)
    side = sorted(np.hypot(*(poly[i] - poly[(i + 1) % 4])) for i in range(4))
    assert 135 < side[-1] < 148 and 10 < side[0] < 18
    box = mask_box(poly, (200, 200))
    assert box.x_px <= 50 + 1e-3 and box.x_px + box.w_px >= 160 - 1e-3
    # bounds are clipped to the frame
    clipped = mask_box(np.array([[-5.0, -3.0], [210.0, -3.0], [210.0, 40.0], [-5.0, 40.0]]), (100, 200))
    assert (clipped.x_px, clipped.y_px, clipped.w_px, clipped.h_px) == (0.0, 0.0, 200.0, 40.0)


def test_pvtpp_visual_predictors_take_siammasks_neck_features(weights):
    """``xavier-siammask-v1`` (~71 ms) names this tracker; P_V and P_MV take its 256-channel
    7 x 7 template and 31 x 31 search features and forecast from them."""
    profile = resolve_profile("xavier-siammask-v1")
    assert profile.track.mean_ms == 71.0 and TRACKERS.resolve(profile.model).id == "siammask-r50-v1"
    frames, boxes = default_sequence(n_frames=6)  # five updates: enough motions to forecast
    tracker = load_tracker("siammask-r50-v1", checkpoint=weights)
    tracker.init(frames[0], boxes[0])
    init = tracker.features()
    assert tuple(init.template.shape) == (1, 256, 7, 7) and init.search is None
    fed = []
    for f in range(1, len(frames)):
        out = tracker.track(frames[f])
        feats = tracker.features()
        assert tuple(feats.search.shape) == (1, 256, 31, 31)
        fed.append((TrackResult(f, out.box, out.score, f / 30, (f + 1) / 30, out.unclipped_box), feats))
    for pid in ("pvtpp-v", "pvtpp-mv"):
        forecasts = []
        for scale in (1.0, 0.0):
            pred = pvtpp.load_predictor(pid)
            pred.reset(boxes[0], 0, (frames[0].shape[1], frames[0].shape[0]))
            for result, feats in fed:
                search = feats.search * scale
                pred.update(result, type(feats)(template=feats.template, search=search))
            (p,) = pred.predict([len(frames) + 1.0])
            assert p.source is PredictionSource.PREDICTOR and all(math.isfinite(v) for v in p.box.to_xywh())
            forecasts.append(p.box)
        assert forecasts[0] != forecasts[1], f"{pid}: the forecast does not depend on the search features"
