"""Dynamic temporal sampling."""

import numpy as np
import pytest

from pvtpp.predictors.motion_factor import box_motion
from pvtpp.train.sampling import SamplingConfig, TemporalSampler, xywh_to_center
from pvtpp.train.trajectories import TrajectoryConfig, make_trajectories


def _line(n=60, vx=2.0, vy=-1.0):
    f = np.arange(n, dtype=float)
    return np.stack([100 + vx * f, 200 + vy * f, 30 + 0.1 * f, np.full(n, 20.0)], axis=1)


def test_strides_targets_and_motion_factor():
    traj = _line()
    s = TemporalSampler([traj], SamplingConfig())
    rng = np.random.default_rng(0)
    strides = set()
    for _ in range(200):
        smp = s.sample(rng)
        strides.add(smp.stride)
        L = smp.stride
        assert np.all(np.diff(smp.input_frames) == L) and len(smp.input_frames) == 4
        assert smp.target_frames == tuple(smp.input_frames[-1] + n for n in (1, 2, 3))
        assert abs(smp.template_frame - smp.input_frames[0]) <= 100
        c = xywh_to_center(traj[list(smp.input_frames)])
        m = box_motion(c[:-1], c[1:])
        np.testing.assert_allclose(smp.motion[:, :4], m)
        np.testing.assert_allclose(smp.motion[:, 4:], m / L)
        np.testing.assert_allclose(smp.scale, np.abs(m).mean(axis=0) / L)
        want = box_motion(c[-1][None], xywh_to_center(traj[list(smp.target_frames)]))
        np.testing.assert_allclose(smp.target, want)
    assert strides == {3, 4, 5}


def test_same_seed_same_batches_and_shapes():
    trajs = make_trajectories(TrajectoryConfig(num_sequences=5, length_frames=80), seed=3)
    s = TemporalSampler(trajs, SamplingConfig(num_targets=6, latency_frames=2, jitter_frames=2))
    a = s.batch(np.random.default_rng(7), 16)
    b = s.batch(np.random.default_rng(7), 16)
    np.testing.assert_array_equal(a.motion, b.motion)
    assert a.motion.shape == (16, 3, 8) and a.target.shape == (16, 6, 4) and a.input_boxes.shape == (16, 4, 4)
    assert set(a.stride.tolist()) <= {1.0, 2.0, 3.0, 4.0, 5.0}
    c = s.batch(np.random.default_rng(8), 16)
    assert not np.array_equal(a.motion, c.motion)


def test_bad_trajectories_are_rejected():
    with pytest.raises(ValueError, match="no trajectory is long enough: need 19 frames"):
        TemporalSampler([_line(10)], SamplingConfig())
    bad = _line()
    bad[5, 2] = np.nan
    with pytest.raises(ValueError, match="trajectory 1: boxes must be finite"):
        TemporalSampler([_line(), bad], SamplingConfig())
    with pytest.raises(ValueError, match="latency_frames"):
        SamplingConfig(latency_frames=0, jitter_frames=2)


def test_synthetic_trajectories_are_seeded_and_inside_the_image():
    cfg = TrajectoryConfig(num_sequences=4, length_frames=100)
    a = make_trajectories(cfg, 5)
    np.testing.assert_array_equal(a[2], make_trajectories(cfg, 5)[2])
    assert not np.array_equal(a[0], make_trajectories(cfg, 6)[0])
    for t in a:
        c = xywh_to_center(t)
        assert np.all(c[:, 0] >= 0) and np.all(c[:, 0] <= 640) and np.all(c[:, 1] <= 480)
        assert np.all(t[:, 2:] > 0)


def test_input_noise_only_on_the_chosen_fraction_and_labels_from_the_noisy_box():
    traj = _line(80)
    clean = TemporalSampler([traj], SamplingConfig())
    noisy = TemporalSampler([traj], SamplingConfig(input_noise=0.05, input_noise_prob=0.5))
    rng = np.random.default_rng(3)
    n_noisy = 0
    for _ in range(200):
        smp = noisy.sample(rng)
        gt = traj[list(smp.input_frames)]
        if not np.allclose(smp.input_boxes, gt):
            n_noisy += 1
            # the labels run from the (noisy) last input box to the true target boxes
            c = xywh_to_center(smp.input_boxes)
            want = box_motion(c[-1][None], xywh_to_center(traj[list(smp.target_frames)]))
            np.testing.assert_allclose(smp.target, want)
    assert 70 < n_noisy < 130
    smp = clean.sample(np.random.default_rng(3))
    np.testing.assert_allclose(smp.input_boxes, traj[list(smp.input_frames)])
    with pytest.raises(ValueError, match="input_noise_prob"):
        SamplingConfig(input_noise_prob=1.5)
