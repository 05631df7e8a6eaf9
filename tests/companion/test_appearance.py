"""The colour check of the tracked boxes (companion.appearance.AppearanceWatch): on hand-made images,
and in a companion on loopback MAVLink whose tracker keeps a full score on something of another
colour."""

from __future__ import annotations

import numpy as np
import pytest

from companion.appearance import (
    APPEARANCE_REASON,
    AppearanceWatch,
    AppearanceWatchConfig,
    colour_histogram,
)
from companion.config import CompanionConfig
from pvtpp.clock import VirtualClock
from pvtpp.config import ConfigError, from_dict
from pvtpp.types import Box
from tests.companion.doubles import SyntheticCamera
from tests.companion.harness import make_rig

GREEN, GREY = (60, 140, 60), (128, 128, 128)  # BGR


def _scene() -> np.ndarray:
    """Left half green, right half grey."""
    img = np.empty((100, 200, 3), np.uint8)
    img[:, :100] = GREEN
    img[:, 100:] = GREY
    return img


ON_GREEN, ON_GREY = Box.from_center((50, 50, 40, 40)), Box.from_center((150, 50, 40, 40))


def test_the_watch_refuses_once_the_median_of_its_window_has_left_the_target():
    w = AppearanceWatch(AppearanceWatchConfig(min_similarity=0.5, window=4))
    img = _scene()
    w.start(img, ON_GREEN)
    assert [w.check(img, ON_GREEN) for _ in range(5)] == [""] * 5
    # similarities 1, 1, 1, 0 -> median 1; 1, 1, 0, 0 -> 0.5 (not below); 1, 0, 0, 0 -> 0
    got = [w.check(img, ON_GREY) for _ in range(4)]
    assert got[:2] == ["", ""] and got[2].startswith("appearance 0.00 < 0.50") and got[3]
    assert w.refusing and w.refusals == 2
    # back on the target: the median comes back with the window
    back = [w.check(img, ON_GREEN) for _ in range(3)]
    assert back[0] and back[1] == "" and back[2] == "" and not w.refusing
    # a re-acquired track starts a new window on the same model
    for _ in range(3):
        w.check(img, ON_GREY)
    assert w.refusing
    w.resume()
    assert not w.refusing and w.check(img, ON_GREY) == ""  # one box is not a window


def test_a_box_outside_the_image_is_not_judged_and_a_track_needs_a_start():
    w = AppearanceWatch(AppearanceWatchConfig(window=1))
    img = _scene()
    assert w.check(img, ON_GREY) == ""  # no model yet: nothing to compare with
    w.start(img, ON_GREEN)
    assert w.check(img, Box.from_center((500, 500, 10, 10))) == ""
    assert w.check(img, ON_GREY).startswith("appearance")


def test_a_strided_histogram_of_a_large_box_is_the_full_ones_on_even_colours():
    img = _scene()
    big = Box(0, 0, 200, 100)
    full = colour_histogram(img, big)
    sampled = colour_histogram(img, big, max_pixels=64)
    assert full is not None and sampled is not None
    assert np.abs(full - sampled).max() < 0.1  # the same two colours in about the same shares
    assert colour_histogram(img, ON_GREEN, max_pixels=16).max() == pytest.approx(1.0)


def test_the_config_rejects_bad_values_and_unknown_keys():
    with pytest.raises(ValueError, match="min_similarity"):
        AppearanceWatchConfig(min_similarity=1.5)
    with pytest.raises(ValueError, match="window"):
        AppearanceWatchConfig(window=0)
    with pytest.raises(ConfigError, match="windw"):
        from_dict(CompanionConfig, {"tracking": {"appearance_watch": {"windw": 3}}})


def _blue_target_frames(first: int, last: int) -> dict[int, np.ndarray]:
    """From ``first`` on the square is blue, not white: the blob tracker still finds it (its blue
    channel is bright) and scores it 1.0."""
    camera = SyntheticCamera(VirtualClock())
    out = {}
    for k in range(first, last):
        img = camera.image_at(k / camera.fps)
        img[np.all(img == 230, axis=2)] = (230, 20, 20)
        out[k] = img
    return out


@pytest.mark.parametrize("recoloured", [False, True])
def test_a_track_that_keeps_its_score_on_other_colours_coasts_and_is_lost(recoloured):
    cfg = CompanionConfig()
    cfg.safety.coast_s = 0.5
    bad = _blue_target_frames(30, 200) if recoloured else None
    with make_rig(14771, 14772, config=cfg, bad_frames=bad) as rig:
        watch = AppearanceWatch(AppearanceWatchConfig(window=4))
        rig.companion.pipeline.appearance = watch
        rig.step(n=3)
        assert rig.companion.request_track(rig.camera_src.true_box(rig.clock.now_s()), rig.clock.now_s())
        rig.step(n=250)  # 2.5 s
        sup = rig.companion.supervisor
        states = [(c.new.value, c.why) for c in sup.changes]
        invalid = rig.companion.pipeline.stats.invalid
    if not recoloured:  # the white square all along: never refused
        assert states == [("ACTIVE", states[0][1])] and APPEARANCE_REASON not in invalid
        assert watch.refusals == 0
        return
    assert [s for s, _ in states] == ["ACTIVE", "COASTING", "LOST"]
    assert states[1][1] == f"no usable observation ({APPEARANCE_REASON})"
    assert sup.changes[1].t_s > 1.0  # from frame 30 on, once three of the four boxes were blue
    assert invalid[APPEARANCE_REASON] == watch.refusals > 0


def test_the_histogram_counts_the_bins_numpys_histogram2d_does():
    """One bincount pass instead of np.histogram2d, bin for bin, bin edges included (images
    quantised to multiples of 64 put many chromaticities exactly on an edge)."""
    from companion.appearance import BINS, CORE

    rng = np.random.default_rng(3)
    for k in range(60):
        img = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
        if k % 2:
            img = (img // 64 * 64).astype(np.uint8)
        box = Box.from_center((40, 30, rng.uniform(10, 70), rng.uniform(10, 50)))
        x0, y0 = int(box.cx_px - box.w_px * CORE / 2), int(box.cy_px - box.h_px * CORE / 2)
        x1, y1 = int(box.cx_px + box.w_px * CORE / 2) + 1, int(box.cy_px + box.h_px * CORE / 2) + 1
        px = img[max(y0, 0) : y1, max(x0, 0) : x1].reshape(-1, 3).astype(np.float64)
        total = px.sum(axis=1) + 1e-9
        ref, _, _ = np.histogram2d(px[:, 2] / total, px[:, 1] / total, bins=BINS, range=((0, 1), (0, 1)))
        assert np.array_equal(colour_histogram(img, box), ref / ref.sum())


def test_the_watch_is_built_only_when_the_config_asks_for_it():
    from companion.factory import appearance_watch

    cfg = from_dict(CompanionConfig, {"tracking": {"appearance_watch": {"enabled": True, "window": 5}}})
    watch = appearance_watch(cfg.tracking)
    assert isinstance(watch, AppearanceWatch) and watch.config.window == 5
    assert appearance_watch(CompanionConfig().tracking) is None  # off by default (docs/missions.md)
