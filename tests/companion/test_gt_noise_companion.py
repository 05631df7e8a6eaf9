"""``gt-noise`` in the companion: fed the ground truth of the frame it processes, refused without a
ground-truth stream (issue 18)."""

from __future__ import annotations

import dataclasses

import pytest

from companion.cli import main
from companion.config import CameraConfig, CompanionConfig, LogConfig, TrackingConfig
from companion.factory import build_companion, configured_tracker, ground_truth_problem, tracker_settings
from companion.groundtruth import GroundTruthFeed
from companion.pipeline import FixedLatency, TrackingPipeline
from companion.wire import GroundTruth, Visibility
from pvtpp.clock import VirtualClock
from pvtpp.config import ConfigError
from pvtpp.predictors.loading import torch_available
from pvtpp.trackers.gt_noise import GtNoiseConfig, GtNoiseTracker
from pvtpp.trackers.siamrpn_adaptive import AdaptiveConfig
from tests.companion.doubles import ConstantVelocityPredictor, SyntheticCamera

EXACT = GtNoiseConfig(center_noise=0.0, size_noise=0.0, drift=0.0)


def test_the_pipeline_tells_gt_noise_the_index_of_each_frame_it_processes():
    """45 ms per frame at 30 fps: frames are skipped, and each result is the truth of its own frame
    (the old pipeline never called set_frame_index: gt-noise read frames 1, 2, 3... instead)."""
    clock = VirtualClock()
    cam = SyntheticCamera(clock)
    truth = {}

    def gt(f: int):
        truth[f] = cam.true_box(f / 30.0)
        return truth[f]

    pipe = TrackingPipeline(
        GtNoiseTracker(gt, EXACT), ConstantVelocityPredictor(), clock, latency=FixedLatency(0.045)
    )
    frames = cam.poll()
    pipe.feed(frames)
    pipe.start(frames[0], cam.true_box(0.0))
    obs = []
    for _ in range(60):
        clock.advance_s(0.01)
        pipe.feed(cam.poll())
        obs += pipe.step(clock.now_s())
    idx = [o.frame_index for o in obs]
    assert idx[:5] == [1, 2, 3, 5, 6] and len(obs) > 8  # frame 4 was dropped as stale
    for o in obs:
        assert o.valid and o.output.score == pytest.approx(1.0)
        want = cam.true_box(o.frame_index / 30.0)
        assert o.box.center_distance_px(want) < 1e-9 and o.box.w_px == pytest.approx(want.w_px)
    # asked only for the frames it processed (and the one in flight)
    assert sorted(truth)[: len(idx)] == idx and len(truth) <= len(idx) + pipe.in_flight


def _gt_msg(frame_index: int, visibility=Visibility.IN_VIEW) -> GroundTruth:
    return GroundTruth(
        frame_index,
        frame_index * 33_333_333,
        10.0 + frame_index,
        20.0,
        8.0,
        6.0,
        visibility,
        1.0,
        0.0,
        0.0,
        0.0,
        0.0,
    )


class _Session:
    def declare_subscriber(self, key, cb):
        return self

    def undeclare(self):
        pass


def test_the_ground_truth_feed_gives_boxes_by_frame_and_does_not_wait_past_a_newer_frame():
    feed = GroundTruthFeed(_Session())
    feed.add(_gt_msg(3))
    feed.add(_gt_msg(4, Visibility.OUT_OF_VIEW))
    feed.add(_gt_msg(6))
    assert feed.box(3).to_xywh() == (13.0, 20.0, 8.0, 6.0)
    assert feed.box(4) is None  # out of view
    # frame 5's ground truth never came and frame 6's did: no wait (a long timeout would hang here)
    assert feed.box(5, wait_s=60.0) is None


def _no_gt_config(tmp_path, **kw) -> CompanionConfig:
    return CompanionConfig(
        camera=CameraConfig(url=kw.pop("camera", "file:/nonexistent.avi")),
        tracking=TrackingConfig(tracker="gt-noise", predictor="none", latency="45ms"),
        log=LogConfig(path=str(tmp_path / "f.jsonl"), **kw),
    )


def test_gt_noise_is_refused_without_a_ground_truth_stream(tmp_path, capsys):
    cfg = _no_gt_config(tmp_path)
    assert "not a flight_sim (zenoh:) camera" in ground_truth_problem(cfg)
    with pytest.raises(
        ConfigError,
        match=r"key 'tracking.tracker': tracker 'gt-noise' needs the simulator's ground-truth stream",
    ):
        build_companion(cfg, VirtualClock())
    off = _no_gt_config(tmp_path, camera="zenoh:", ground_truth=False)
    assert "log.ground_truth: false" in ground_truth_problem(off)
    with pytest.raises(ConfigError, match="log.ground_truth"):
        build_companion(off, VirtualClock())
    assert ground_truth_problem(dataclasses.replace(off, log=LogConfig(path=off.log.path))) is None
    log = str(tmp_path / "f.jsonl")
    assert (
        main(["run", "--set", "tracking.tracker=gt-noise", "--camera", "file:/nonexistent.avi", "--log", log])
        == 2
    )
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and out[0].startswith("companion run: ") and "ground-truth stream" in out[0]
    assert not (tmp_path / "f.jsonl").exists()  # refused before anything opened


def test_tracker_config_is_type_checked_before_anything_opens(tmp_path):
    cfg = _no_gt_config(tmp_path, camera="zenoh:")
    bad = dataclasses.replace(cfg, tracking=dataclasses.replace(cfg.tracking, tracker_config={"noise": 1}))
    with pytest.raises(ConfigError, match=r"tracking.tracker_config.noise': unknown key"):
        build_companion(bad, VirtualClock())
    mil = dataclasses.replace(
        cfg, tracking=dataclasses.replace(cfg.tracking, tracker="opencv-mil-v1", tracker_config={"seed": 1})
    )
    with pytest.raises(ConfigError, match="takes no config"):
        build_companion(mil, VirtualClock())


def test_the_configured_tracker_is_resolved_first_and_built_when_called(tmp_path):
    """``configured_tracker`` (the companion's and the doctor's one builder) checks the tracker's
    settings when it is made, and builds with them (and ``ground_truth=``) when called."""
    cfg = _no_gt_config(tmp_path, camera="zenoh:")
    bad = dataclasses.replace(cfg, tracking=dataclasses.replace(cfg.tracking, tracker_config={"noise": 1}))
    with pytest.raises(ConfigError, match=r"tracking.tracker_config.noise': unknown key"):
        configured_tracker(bad)
    seeded = dataclasses.replace(cfg, tracking=dataclasses.replace(cfg.tracking, seed=7))
    build = configured_tracker(seeded)
    tracker = build(ground_truth=lambda frame_index: None)
    assert isinstance(tracker, GtNoiseTracker) and tracker.config == GtNoiseConfig(seed=7)


def test_gt_noise_settings_take_the_run_seed_unless_they_name_one(tmp_path):
    cfg = _no_gt_config(tmp_path, camera="zenoh:")
    t = dataclasses.replace(cfg.tracking, seed=7)
    assert tracker_settings(dataclasses.replace(cfg, tracking=t)) == GtNoiseConfig(seed=7)
    named = dataclasses.replace(t, tracker_config={"seed": 3, "dropout_prob": 0.5})
    assert tracker_settings(dataclasses.replace(cfg, tracking=named)) == GtNoiseConfig(
        seed=3, dropout_prob=0.5
    )
    from_file = dataclasses.replace(t, tracker_checkpoint="noise.yaml")  # its config file decides
    assert tracker_settings(dataclasses.replace(cfg, tracking=from_file)) is None
    # the default (visual) tracker's own settings: its template update, no seed
    assert tracker_settings(CompanionConfig()) == AdaptiveConfig()
    assert tracker_settings(CompanionConfig(tracking=TrackingConfig(tracker="siamrpn-tiny-v1"))) is None


#: the visual predictors that load here (the onboard install has no torch: only the ONNX one)
VISUAL = ["pvtpp-mv-onnx"] + (["pvtpp-mv"] if torch_available() else [])


@pytest.mark.parametrize("predictor", VISUAL)
@pytest.mark.parametrize("tracker", ["gt-noise", "opencv-mil-v1"])
def test_a_visual_predictor_with_a_tracker_that_gives_no_features_is_refused_at_start(
    tmp_path, tracker, predictor
):
    """pvtpp-mv reads the tracker's template and search features: with gt-noise (or an OpenCV
    tracker) every update failed, one warning a frame, and the mission flew on a failed predictor
    (85.8 px on brake at ~45 ms against pvtpp-m's 4.3). Refused before anything opens."""
    cfg = _no_gt_config(tmp_path, camera="zenoh:")
    cfg = dataclasses.replace(
        cfg, tracking=dataclasses.replace(cfg.tracking, tracker=tracker, predictor=predictor)
    )
    with pytest.raises(
        ConfigError,
        match=rf"key 'tracking.predictor': predictor '{predictor}' needs the tracker's template and search "
        rf"features, and tracker '{tracker}' gives none",
    ):
        build_companion(cfg, VirtualClock())
    assert not (tmp_path / "f.jsonl").exists()
