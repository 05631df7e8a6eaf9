"""Seeded synthetic box-trajectory sequences with attributes (for demos and tests).

Each sequence is a target box moving over a textured background: the centre velocity follows an
Ornstein-Uhlenbeck process (a few sequences get occasional abrupt velocity kicks, like camera
motion), the size oscillates in log-scale, and the box bounces off the image border. The same
``seed`` always gives the same boxes and the same images.

Attributes (UAV123 names) are derived from the generated trajectory:

* ``FM`` fast motion: mean centre speed above 0.06 box diagonals per frame;
* ``SV`` scale variation: largest / smallest box area above 2;
* ``LR`` low resolution: some frame with box area below 400 px^2;
* ``CM`` camera motion: the sequence has abrupt velocity kicks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pvtpp.data.base import Dataset, Sequence

__all__ = ["SYNTHETIC_ATTRIBUTES", "SyntheticConfig", "SyntheticFrames", "make_synthetic"]

SYNTHETIC_ATTRIBUTES = ("CM", "FM", "LR", "SV")


@dataclass(frozen=True)
class SyntheticConfig:
    n_sequences: int = 8
    n_frames: int = 300
    seed: int = 0
    fps: float = 30.0
    image_width_px: int = 640
    image_height_px: int = 480

    def __post_init__(self) -> None:
        if self.n_sequences < 1 or self.n_frames < 2:
            raise ValueError("synthetic dataset needs n_sequences >= 1 and n_frames >= 2")
        if self.image_width_px < 64 or self.image_height_px < 64:
            raise ValueError("synthetic images must be at least 64 x 64 px")


class SyntheticFrames:
    """Renders frame ``i``: a seeded noise texture with the target drawn as a checkered box."""

    def __init__(self, gt_xywh: np.ndarray, width_px: int, height_px: int, seed: int) -> None:
        self._gt = np.asarray(gt_xywh, dtype=np.float64)
        self._w, self._h = int(width_px), int(height_px)
        self._seed = seed
        self._background: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self._gt.shape[0])

    def _bg(self) -> np.ndarray:
        if self._background is None:
            rng = np.random.default_rng([self._seed, 7])
            coarse = rng.integers(40, 140, size=(self._h // 8 + 1, self._w // 8 + 1, 3), dtype=np.uint8)
            self._background = np.repeat(np.repeat(coarse, 8, axis=0), 8, axis=1)[: self._h, : self._w]
        return self._background

    def read(self, index: int) -> np.ndarray:
        if not 0 <= index < len(self):
            raise IndexError(f"frame {index} out of range (0..{len(self) - 1})")
        img = self._bg().copy()
        x, y, w, h = self._gt[index]
        x1, y1 = max(int(np.rint(x)), 0), max(int(np.rint(y)), 0)
        x2, y2 = min(int(np.rint(x + w)), self._w), min(int(np.rint(y + h)), self._h)
        if x2 > x1 and y2 > y1:
            yy, xx = np.mgrid[y1:y2, x1:x2]
            checker = (((xx - x1) // 6 + (yy - y1) // 6) % 2).astype(bool)
            patch = img[y1:y2, x1:x2]
            patch[checker] = (20, 200, 240)
            patch[~checker] = (200, 40, 40)
        return img


def _trajectory(rng: np.random.Generator, cfg: SyntheticConfig, fast: bool, kicks: bool) -> np.ndarray:
    n, wimg, himg = cfg.n_frames, cfg.image_width_px, cfg.image_height_px
    base = rng.uniform(14.0, 90.0)
    aspect = rng.uniform(0.6, 1.6)
    w0, h0 = base * np.sqrt(aspect), base / np.sqrt(aspect)
    amp = rng.uniform(0.0, 0.6)
    period = rng.uniform(80.0, 240.0)
    phase = rng.uniform(0, 2 * np.pi)
    t = np.arange(n)
    log_s = amp * np.sin(2 * np.pi * t / period + phase)
    w, h = w0 * np.exp(log_s), h0 * np.exp(log_s)
    sigma_v = (1.2 if fast else 0.35) * base / 40.0
    theta = 0.05
    c = np.array([rng.uniform(0.3, 0.7) * wimg, rng.uniform(0.3, 0.7) * himg])
    v = rng.normal(0.0, sigma_v * 3, size=2)
    centres = np.empty((n, 2))
    for i in range(n):
        centres[i] = c
        v = (1 - theta) * v + rng.normal(0.0, sigma_v, size=2)
        if kicks and rng.random() < 0.02:
            v = v + rng.normal(0.0, 6.0 * base / 40.0, size=2)
        c = c + v
        for k, lim in ((0, wimg), (1, himg)):
            if c[k] < 0:
                c[k], v[k] = -c[k], -v[k]
            elif c[k] > lim:
                c[k], v[k] = 2 * lim - c[k], -v[k]
    return np.column_stack([centres[:, 0] - w / 2, centres[:, 1] - h / 2, w, h])


def _attributes(gt: np.ndarray, kicks: bool) -> frozenset[str]:
    cx, cy = gt[:, 0] + gt[:, 2] / 2, gt[:, 1] + gt[:, 3] / 2
    speed = np.hypot(np.diff(cx), np.diff(cy))
    diag = np.hypot(gt[:-1, 2], gt[:-1, 3])
    area = gt[:, 2] * gt[:, 3]
    attrs = set()
    if np.mean(speed / diag) > 0.06:
        attrs.add("FM")
    if area.max() / area.min() > 2.0:
        attrs.add("SV")
    if area.min() < 400.0:
        attrs.add("LR")
    if kicks:
        attrs.add("CM")
    return frozenset(attrs)


def make_synthetic(config: SyntheticConfig | None = None, **kwargs: object) -> Dataset:
    """The synthetic dataset for ``config`` (or keyword overrides of the default config)."""
    cfg = config if config is not None else SyntheticConfig(**kwargs)  # type: ignore[arg-type]
    seqs = []
    for i in range(cfg.n_sequences):
        rng = np.random.default_rng([cfg.seed, i])
        fast = bool(i % 2)
        kicks = i % 4 >= 2
        gt = _trajectory(rng, cfg, fast, kicks)
        frames = SyntheticFrames(gt, cfg.image_width_px, cfg.image_height_px, seed=cfg.seed * 1000 + i)
        seqs.append(
            Sequence(
                name=f"synth{i:03d}",
                gt_xywh=gt,
                fps=cfg.fps,
                attributes=_attributes(gt, kicks),
                image_size_px=(cfg.image_width_px, cfg.image_height_px),
                frames=frames,
                source=f"synthetic(seed={cfg.seed}, sequence={i})",
            )
        )
    return Dataset("synthetic", tuple(seqs), f"synthetic:seed={cfg.seed}", SYNTHETIC_ATTRIBUTES)
