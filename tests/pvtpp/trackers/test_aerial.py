import numpy as np

from pvtpp.data.aerial import AerialConfig, generate_sequence


def test_same_seed_same_frames_bit_for_bit():
    cfg = AerialConfig(width_px=320, height_px=240, n_frames=6)
    a, b = generate_sequence(7, cfg), generate_sequence(7, cfg)
    assert all(np.array_equal(x, y) for x, y in zip(a.frames, b.frames))
    assert a.boxes == b.boxes
    c = generate_sequence(8, cfg)
    assert not np.array_equal(a.frames[0], c.frames[0])


def test_frames_and_boxes_are_consistent():
    cfg = AerialConfig(n_frames=30)
    for seed in (1, 2, 3):
        s = generate_sequence(seed, cfg)
        assert len(s.frames) == len(s.boxes) == 30
        assert s.frames[0].shape == (480, 640, 3) and s.frames[0].dtype == np.uint8
        for b in s.boxes:
            assert b.is_valid() and b.x_px >= 0 and b.y_px >= 0
            assert b.x_px + b.w_px <= 640 and b.y_px + b.h_px <= 480
            assert 4 <= b.w_px <= 200 and 4 <= b.h_px <= 200
        # the target moves in the image and changes its box over the sequence
        d = s.boxes[0].center_distance_px(s.boxes[-1])
        shape_change = abs(s.boxes[0].w_px - s.boxes[-1].w_px) + abs(s.boxes[0].h_px - s.boxes[-1].h_px)
        assert d > 2 or shape_change > 2


def test_target_pixels_differ_from_the_ground_around_them():
    s = generate_sequence(4, AerialConfig(n_frames=2, noise_sigma=0.0, blur_prob=0.0))
    b = s.boxes[0]
    f = s.frames[0].astype(np.float32)
    x0, y0, x1, y1 = (int(v) for v in b.to_corners())
    inner = f[y0:y1, x0:x1].reshape(-1, 3).mean(0)
    ring = np.concatenate(
        [f[max(0, y0 - 30) : y0, x0:x1].reshape(-1, 3), f[y1 : y1 + 30, x0:x1].reshape(-1, 3)]
    )
    assert np.abs(inner - ring.mean(0)).sum() > 10
