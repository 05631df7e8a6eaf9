"""Synthetic top-down aerial image sequences for tracker training and evaluation.

A seeded world (ground texture, roads with lane marks, rooftops, vehicles and people seen from
above) is viewed by a moving, zooming and slowly rotating nadir camera. One object is the target;
others of the same kinds are distractors. Frames may be motion-blurred and noisy. Every frame comes
with the target's axis-aligned ground-truth box (the box of its visible silhouette, in pixels).

Everything is a pure function of ``(config, seed)``: the same seed gives the same frames bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from pvtpp.types import Box

__all__ = ["AerialConfig", "AerialSequence", "generate_sequence", "iter_sequences"]


@dataclass(frozen=True)
class AerialConfig:
    width_px: int = 640
    height_px: int = 480
    n_frames: int = 120
    #: world canvas side length relative to the frame's larger side
    world_scale: float = 2.2
    n_distractors: int = 4
    #: probability that the target is a person (else a vehicle)
    person_prob: float = 0.3
    #: target speed range in world px / frame
    speed_px: tuple[float, float] = (1.0, 5.0)
    #: camera zoom range (image px per world px) over the sequence
    zoom_range: tuple[float, float] = (0.7, 1.4)
    #: max camera rotation rate, degrees per frame
    cam_rot_deg: float = 0.4
    blur_prob: float = 0.25
    noise_sigma: float = 4.0


@dataclass(frozen=True)
class AerialSequence:
    name: str
    frames: list[np.ndarray]  # H x W x 3 uint8 BGR
    boxes: list[Box]  # target ground truth per frame
    target_kind: str

    def __len__(self) -> int:
        return len(self.frames)


def _fractal_noise(rng: np.random.Generator, h: int, w: int, octaves: int = 5) -> np.ndarray:
    import cv2

    out = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cells = 2 ** (o + 2)
        small = rng.random((cells, max(2, cells * w // h)), dtype=np.float32)
        out += amp * cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.55
    out /= total
    return (out - out.min()) / max(1e-6, float(out.max() - out.min()))


def _ground(rng: np.random.Generator, side: int) -> np.ndarray:
    import cv2

    n1 = _fractal_noise(rng, side, side)
    n2 = _fractal_noise(rng, side, side, octaves=3)
    palettes = [
        ((40, 95, 60), (70, 140, 110)),  # grass (BGR)
        ((70, 110, 130), (110, 150, 170)),  # dry soil
        ((60, 85, 70), (95, 125, 115)),  # scrub
        ((110, 115, 120), (150, 155, 160)),  # urban concrete
    ]
    lo, hi = palettes[int(rng.integers(len(palettes)))]
    lo_a, hi_a = np.array(lo, np.float32), np.array(hi, np.float32)
    img = lo_a + (hi_a - lo_a) * n1[..., None]
    img *= (0.85 + 0.3 * n2)[..., None]
    img += rng.normal(0, 6, img.shape).astype(np.float32)
    img = np.clip(img, 0, 255).astype(np.uint8)
    # fields / patches
    for _ in range(int(rng.integers(3, 8))):
        pts = rng.integers(0, side, (int(rng.integers(3, 6)), 2)).astype(np.int32)
        col = tuple(int(v) for v in rng.integers(30, 180, 3))
        overlay = img.copy()
        cv2.fillConvexPoly(overlay, cv2.convexHull(pts), col)
        img = cv2.addWeighted(overlay, 0.35, img, 0.65, 0)
    # roads with lane markings
    for _ in range(int(rng.integers(1, 4))):
        p0 = rng.integers(0, side, 2)
        ang = rng.uniform(0, math.pi)
        d = np.array([math.cos(ang), math.sin(ang)]) * side * 2
        a, b = (p0 - d).astype(int), (p0 + d).astype(int)
        width = int(rng.integers(28, 60))
        gray = int(rng.integers(55, 95))
        cv2.line(img, tuple(int(v) for v in a), tuple(int(v) for v in b), (gray, gray, gray + 5), width)
        cv2.line(img, tuple(int(v) for v in a), tuple(int(v) for v in b), (200, 200, 200), 2)
    # rooftops
    for _ in range(int(rng.integers(4, 14))):
        c = rng.uniform(0, side, 2)
        wh = rng.uniform(25, 90, 2)
        ang = rng.uniform(0, 180)
        pts = cv2.boxPoints(((float(c[0]), float(c[1])), (float(wh[0]), float(wh[1])), float(ang)))
        col = tuple(int(v) for v in rng.integers(60, 220, 3))
        cv2.fillConvexPoly(img, pts.astype(np.int32), col)
        cv2.polylines(img, [pts.astype(np.int32)], True, tuple(max(0, v - 40) for v in col), 2)
    return cv2.GaussianBlur(img, (3, 3), 0)


def _sprite(rng: np.random.Generator, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """A top-down sprite (BGR, alpha mask) pointing along +x."""
    import cv2

    if kind == "vehicle":
        L, W = int(rng.integers(34, 60)), 0
        W = int(L * rng.uniform(0.42, 0.55))
        img = np.zeros((W + 4, L + 4, 3), np.uint8)
        mask = np.zeros((W + 4, L + 4), np.uint8)
        body = tuple(int(v) for v in rng.integers(20, 240, 3))
        cv2.rectangle(img, (2, 2), (L + 1, W + 1), body, -1)
        cv2.rectangle(mask, (2, 2), (L + 1, W + 1), 255, -1)
        # windshield, rear window, roof
        glass = (40, 35, 30)
        cv2.rectangle(img, (int(L * 0.62), 5), (int(L * 0.75), W - 2), glass, -1)
        cv2.rectangle(img, (int(L * 0.12), 5), (int(L * 0.22), W - 2), glass, -1)
        roof = tuple(min(255, int(v * 1.15) + 10) for v in body)
        cv2.rectangle(img, (int(L * 0.25), 6), (int(L * 0.6), W - 3), roof, -1)
        if rng.random() < 0.5:  # stripe
            stripe = tuple(int(v) for v in rng.integers(0, 255, 3))
            cv2.line(img, (2, W // 2 + 2), (L + 1, W // 2 + 2), stripe, 2)
    else:
        R = int(rng.integers(7, 12))
        s = 2 * R + 6
        img = np.zeros((s, s, 3), np.uint8)
        mask = np.zeros((s, s), np.uint8)
        shirt = tuple(int(v) for v in rng.integers(20, 250, 3))
        cv2.ellipse(img, (s // 2, s // 2), (int(R * 0.6), R), 0, 0, 360, shirt, -1)
        cv2.ellipse(mask, (s // 2, s // 2), (int(R * 0.6), R), 0, 0, 360, 255, -1)
        hair = tuple(int(v) for v in rng.integers(10, 90, 3))
        cv2.circle(img, (s // 2 + 1, s // 2), max(2, R // 2), hair, -1)
    return img, mask


class _Actor:
    def __init__(self, rng: np.random.Generator, kind: str, side: int, speed: tuple[float, float]) -> None:
        self.kind = kind
        self.sprite, self.mask = _sprite(rng, kind)
        self.pos = rng.uniform(side * 0.3, side * 0.7, 2)
        self.heading = rng.uniform(-math.pi, math.pi)
        slow = 0.35 if kind == "person" else 1.0
        self.speed = rng.uniform(*speed) * slow
        self.turn = 0.0
        self.side = side

    def step(self, rng: np.random.Generator) -> None:
        self.turn = 0.9 * self.turn + rng.normal(0, 0.02)
        self.heading += self.turn
        self.speed = max(0.2, self.speed * (1 + rng.normal(0, 0.02)))
        self.pos += self.speed * np.array([math.cos(self.heading), math.sin(self.heading)])
        margin = self.side * 0.2
        for i in range(2):  # steer back towards the middle near the edges
            if self.pos[i] < margin or self.pos[i] > self.side - margin:
                centre = np.array([self.side / 2, self.side / 2])
                want = math.atan2(centre[1] - self.pos[1], centre[0] - self.pos[0])
                self.heading += 0.15 * math.atan2(
                    math.sin(want - self.heading), math.cos(want - self.heading)
                )


def _render_actor(frame: np.ndarray, actor: _Actor, cam: np.ndarray) -> Box | None:
    """Paste ``actor`` into ``frame`` through the 2x3 world->image ``cam``; return its visible box."""
    import cv2

    sh, sw = actor.mask.shape
    c, s = math.cos(actor.heading), math.sin(actor.heading)
    # sprite -> world: rotate about the sprite centre, then translate to pos
    to_world = np.array(
        [[c, -s, actor.pos[0] - c * sw / 2 + s * sh / 2], [s, c, actor.pos[1] - s * sw / 2 - c * sh / 2]]
    )
    m = cam[:, :2] @ to_world
    m = np.concatenate([m[:, :2], (cam[:, :2] @ to_world[:, 2] + cam[:, 2])[:, None]], 1)
    corners = np.array([[0, 0, 1], [sw, 0, 1], [0, sh, 1], [sw, sh, 1]], np.float64) @ m.T
    H, W = frame.shape[:2]
    x0 = max(0, math.floor(corners[:, 0].min()) - 1)
    y0 = max(0, math.floor(corners[:, 1].min()) - 1)
    x1 = min(W, math.ceil(corners[:, 0].max()) + 2)
    y1 = min(H, math.ceil(corners[:, 1].max()) + 2)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    ml = m.copy()
    ml[:, 2] -= [x0, y0]
    size = (x1 - x0, y1 - y0)
    patch = cv2.warpAffine(actor.sprite, ml, size, flags=cv2.INTER_LINEAR)
    alpha = cv2.warpAffine(actor.mask, ml, size, flags=cv2.INTER_LINEAR)
    # shadow, offset down-right
    region = frame[y0:y1, x0:x1].astype(np.float32)
    a = alpha.astype(np.float32)[..., None] / 255.0
    shadow = np.roll(np.roll(a, 3, 0), 3, 1) * 0.35
    region *= 1 - shadow
    region = region * (1 - a) + patch.astype(np.float32) * a
    frame[y0:y1, x0:x1] = np.clip(region, 0, 255).astype(np.uint8)
    ys, xs = np.nonzero(alpha > 127)
    if len(xs) == 0:
        return None
    return Box(x0 + xs.min(), y0 + ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1)


def generate_sequence(seed: int, config: AerialConfig | None = None) -> AerialSequence:
    """One sequence, fully determined by ``seed`` and ``config``."""
    import cv2

    cfg = config or AerialConfig()
    rng = np.random.default_rng(seed)
    W, H = cfg.width_px, cfg.height_px
    side = int(max(W, H) * cfg.world_scale)
    world = _ground(rng, side)
    t_kind = "person" if rng.random() < cfg.person_prob else "vehicle"
    target = _Actor(rng, t_kind, side, cfg.speed_px)
    if t_kind == "person":
        target.pos = rng.uniform(side * 0.4, side * 0.6, 2)
    others = [
        _Actor(
            rng,
            t_kind if rng.random() < 0.6 else ("vehicle" if t_kind == "person" else "person"),
            side,
            cfg.speed_px,
        )
        for _ in range(cfg.n_distractors)
    ]
    # a distractor that looks like the target (same sprite) starts near it, sometimes
    if others and rng.random() < 0.5:
        twin = others[0]
        twin.kind, twin.sprite, twin.mask = target.kind, target.sprite.copy(), target.mask.copy()
        twin.pos = target.pos + rng.uniform(-120, 120, 2)
    zoom0 = rng.uniform(*cfg.zoom_range)
    zoom1 = float(np.clip(zoom0 * rng.uniform(0.6, 1.6), *cfg.zoom_range))
    if t_kind == "person":
        zoom0, zoom1 = zoom0 * 1.5, zoom1 * 1.5
    rot = rng.uniform(-math.pi, math.pi)
    rot_rate = math.radians(rng.uniform(-cfg.cam_rot_deg, cfg.cam_rot_deg))
    cam_pos = target.pos.copy()
    cam_lag = rng.uniform(0.05, 0.2)
    frames: list[np.ndarray] = []
    boxes: list[Box] = []
    blur_on = rng.random() < cfg.blur_prob
    prev_box: Box | None = None
    for f in range(cfg.n_frames):
        if f:
            target.step(rng)
            for o in others:
                o.step(rng)
        # the camera follows the target loosely (a gimbal operator), with jitter
        cam_pos += cam_lag * (target.pos - cam_pos) + rng.normal(0, 1.0, 2)
        u = f / max(1, cfg.n_frames - 1)
        zoom = zoom0 + (zoom1 - zoom0) * (0.5 - 0.5 * math.cos(math.pi * u))
        rot += rot_rate
        c, s = math.cos(rot) * zoom, math.sin(rot) * zoom
        lin = np.array([[c, -s], [s, c]])
        cam = np.concatenate([lin, (np.array([W / 2, H / 2]) - lin @ cam_pos)[:, None]], 1)
        frame = cv2.warpAffine(world, cam, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        for o in others:
            _render_actor(frame, o, cam)
        box = _render_actor(frame, target, cam)
        if box is None:  # out of view: keep the last box clipped (never happens with the follow camera)
            box = prev_box if prev_box is not None else Box(W / 2 - 5, H / 2 - 5, 10, 10)
        if blur_on and rng.random() < 0.5:
            k = int(rng.integers(3, 9))
            kernel = np.zeros((k, k), np.float32)
            ang = rng.uniform(0, math.pi)
            cx = (k - 1) / 2
            cv2.line(
                kernel,
                (round(cx - math.cos(ang) * cx), round(cx - math.sin(ang) * cx)),
                (round(cx + math.cos(ang) * cx), round(cx + math.sin(ang) * cx)),
                1.0,
                1,
            )
            frame = cv2.filter2D(frame, -1, kernel / max(1e-6, kernel.sum()))
        if cfg.noise_sigma > 0:
            noise = rng.normal(0, cfg.noise_sigma, frame.shape).astype(np.float32)
            frame = np.clip(frame.astype(np.float32) + noise, 0, 255).astype(np.uint8)
        frames.append(frame)
        boxes.append(box)
        prev_box = box
    return AerialSequence(name=f"aerial-{seed}", frames=frames, boxes=boxes, target_kind=t_kind)


def iter_sequences(seeds: range | list[int], config: AerialConfig | None = None) -> Iterator[AerialSequence]:
    for seed in seeds:
        yield generate_sequence(int(seed), config)
