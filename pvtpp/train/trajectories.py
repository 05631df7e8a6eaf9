"""Seeded synthetic box trajectories for motion-only training and held-out evaluation.

Each trajectory is a target moving in a ``width × height`` image at 30 fps: velocity follows an
Ornstein-Uhlenbeck process around a per-sequence cruise velocity (whose scale is drawn log-uniformly,
so slow and fast targets both occur), with occasional turns, a slowly drifting log-size, and
reflection at the image borders. The same seed gives the same trajectories on every machine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TrajectoryConfig", "make_trajectories", "make_trajectory"]


@dataclass(frozen=True)
class TrajectoryConfig:
    num_sequences: int = 200
    length_frames: int = 300
    width_px: int = 640
    height_px: int = 480
    speed_min_px: float = 0.5  # per-frame cruise speed range (log-uniform)
    speed_max_px: float = 12.0
    size_min_px: float = 20.0
    size_max_px: float = 120.0
    turn_rate: float = 0.003  # probability per frame of a new cruise direction
    accel_noise: float = 0.03  # OU noise, as a fraction of the cruise speed
    scale_noise: float = 0.004  # per-frame std of the log-size random walk

    def __post_init__(self) -> None:
        if self.num_sequences < 1 or self.length_frames < 2:
            raise ValueError("TrajectoryConfig: needs at least one sequence of at least 2 frames")
        if not 0 < self.speed_min_px <= self.speed_max_px:
            raise ValueError("TrajectoryConfig: needs 0 < speed_min_px <= speed_max_px")
        if not 0 < self.size_min_px <= self.size_max_px < min(self.width_px, self.height_px):
            raise ValueError("TrajectoryConfig: needs 0 < size_min_px <= size_max_px < image size")


def make_trajectory(cfg: TrajectoryConfig, rng: np.random.Generator) -> np.ndarray:
    """One trajectory, ``length_frames × 4`` boxes ``[x, y, w, h]`` (top-left and size, px)."""
    n = cfg.length_frames
    w0 = np.exp(rng.uniform(np.log(cfg.size_min_px), np.log(cfg.size_max_px)))
    aspect = np.exp(rng.uniform(np.log(0.5), np.log(2.0)))
    log_wh = np.log([w0, w0 / aspect])
    log_wh = np.clip(log_wh, np.log(cfg.size_min_px / 2), np.log(cfg.size_max_px))
    speed = np.exp(rng.uniform(np.log(cfg.speed_min_px), np.log(cfg.speed_max_px)))
    heading = rng.uniform(0, 2 * np.pi)
    cruise = speed * np.array([np.cos(heading), np.sin(heading)])
    vel = cruise.copy()
    size_drift = rng.normal(0.0, cfg.scale_noise)
    wh = np.exp(log_wh)
    c = np.array([rng.uniform(wh[0], cfg.width_px - wh[0]), rng.uniform(wh[1], cfg.height_px - wh[1])])
    out = np.empty((n, 4))
    for i in range(n):
        wh = np.exp(log_wh)
        out[i] = (c[0] - wh[0] / 2, c[1] - wh[1] / 2, wh[0], wh[1])
        if rng.random() < cfg.turn_rate:
            heading = rng.uniform(0, 2 * np.pi)
            cruise = speed * np.array([np.cos(heading), np.sin(heading)])
        vel = vel + 0.1 * (cruise - vel) + rng.normal(0.0, cfg.accel_noise * speed, 2)
        c = c + vel
        for d, lim in ((0, cfg.width_px), (1, cfg.height_px)):
            half = wh[d] / 2
            if c[d] < half or c[d] > lim - half:
                c[d] = np.clip(c[d], half, lim - half)
                vel[d] = -vel[d]
                cruise[d] = -cruise[d]
        log_wh = log_wh + size_drift + rng.normal(0.0, cfg.scale_noise, 2)
        log_wh = np.clip(log_wh, np.log(cfg.size_min_px / 2), np.log(cfg.size_max_px))
    return out


def make_trajectories(cfg: TrajectoryConfig, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [make_trajectory(cfg, rng) for _ in range(cfg.num_sequences)]
