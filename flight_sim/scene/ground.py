"""The seeded ground texture: fields with crop rows and hedges, water with shores, roads with markings
under every car path, footpaths under people, a fine tiled detail layer, and its mip levels.

:func:`build_ground_texture` draws it once per (scenario, seed); :class:`GroundTexture` maps ground
points to texels for the renderer's ground warp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from flight_sim.scene.scenarios import GroundSpec

__all__ = ["DETAIL_PERIOD_PX", "DETAIL_REPEATS", "GroundTexture", "build_ground_texture", "tileable_noise"]

DETAIL_PERIOD_PX = 512  # the fine detail pattern repeats every 512 texels (25.6 m at 5 cm)
DETAIL_REPEATS = 4  # the stored detail tile holds 4x4 periods


@dataclass(frozen=True)
class GroundTexture:
    """The ground image: mip levels of a texture whose pixel (col, row) is (east, north) on a grid."""

    levels: tuple[np.ndarray, ...]  # level 0 at res_m, each next one half the resolution
    north_max_m: float
    east_min_m: float
    res_m: float
    detail: np.ndarray | None  # tiled single-channel modulation, 128 = neutral
    detail_res_m: float
    border_bgr: tuple[int, int, int] = (60, 130, 90)  # ground colour beyond the texture

    def tex_from_ground(self, level: int) -> np.ndarray:
        """3x3: (north, east, 1) -> (col, row, 1) on mip ``level``."""
        r = self.res_m * (2**level)
        return np.array(
            [[0.0, 1.0 / r, -self.east_min_m / r], [-1.0 / r, 0.0, self.north_max_m / r], [0, 0, 1.0]]
        )

    def detail_from_ground(self) -> np.ndarray:
        r = self.detail_res_m
        return np.array([[0.0, 1.0 / r, 0.0], [-1.0 / r, 0.0, 0.0], [0.0, 0.0, 1.0]])


_FIELD_COLORS = np.array(
    [
        (60, 140, 90),
        (50, 120, 70),
        (70, 160, 120),
        (80, 170, 180),
        (60, 110, 140),
        (90, 150, 150),
        (45, 100, 60),
        (100, 180, 200),
    ],
    dtype=np.float32,
)


def _split_fields(rng: np.random.Generator, x0: float, y0: float, x1: float, y1: float, out: list) -> None:
    w, h = x1 - x0, y1 - y0
    if max(w, h) < 90.0 or (max(w, h) < 200.0 and rng.random() < 0.3):
        out.append((x0, y0, x1, y1))
        return
    if w > h:
        cut = x0 + w * float(rng.uniform(0.3, 0.7))
        _split_fields(rng, x0, y0, cut, y1, out)
        _split_fields(rng, cut, y0, x1, y1, out)
    else:
        cut = y0 + h * float(rng.uniform(0.3, 0.7))
        _split_fields(rng, x0, y0, x1, cut, out)
        _split_fields(rng, x0, cut, x1, y1, out)


def _dist_to_polylines(p: np.ndarray, polylines: list[np.ndarray]) -> float:
    best = math.inf
    for pl in polylines:
        best = min(best, float(np.min(np.hypot(pl[:, 0] - p[0], pl[:, 1] - p[1]))))
    return best


@dataclass(frozen=True)
class _Grid:
    """Texels of the texture being drawn: column = east from ``e_min_m``, row = south from ``n_max_m``."""

    n_max_m: float
    e_min_m: float
    res_m: float

    def ipx(self, ne: np.ndarray, shift: int = 2) -> np.ndarray:
        """Fixed-point (``shift`` fractional bits) texel coordinates of ground points (N x 2 north, east)."""
        ne = np.asarray(ne, dtype=np.float64).reshape(-1, 2)
        px = np.column_stack([(ne[:, 1] - self.e_min_m) / self.res_m, (self.n_max_m - ne[:, 0]) / self.res_m])
        return np.round(px * (1 << shift)).astype(np.int32)


def _fields(rng: np.random.Generator, rows: int, cols: int, res: float) -> np.ndarray:
    """Fields from a recursive split of the area, each with a colour, crop rows and a hedge border, under a
    low-frequency brightness variation."""
    tex = np.empty((rows, cols, 3), np.uint8)
    fields: list[tuple[float, float, float, float]] = []
    _split_fields(rng, 0.0, 0.0, cols * res, rows * res, fields)
    for x0, y0, x1, y1 in fields:
        col = _FIELD_COLORS[rng.integers(len(_FIELD_COLORS))] * float(rng.uniform(0.85, 1.1))
        c = tuple(int(v) for v in np.clip(col, 0, 255))
        p0 = (int(x0 / res), int(y0 / res))
        p1 = (int(x1 / res), int(y1 / res))
        cv2.rectangle(tex, p0, p1, c, thickness=-1)
        if rng.random() < 0.7:  # crop rows
            dark = tuple(int(v * 0.82) for v in c)
            spacing = float(rng.uniform(1.2, 3.0)) / res
            sub = tex[p0[1] : p1[1] + 1, p0[0] : p1[0] + 1]
            if rng.random() < 0.5:
                for x in np.arange(0, sub.shape[1], spacing):
                    cv2.line(sub, (int(x), 0), (int(x), sub.shape[0]), dark, max(1, int(spacing / 3)))
            else:
                for y in np.arange(0, sub.shape[0], spacing):
                    cv2.line(sub, (0, int(y)), (sub.shape[1], int(y)), dark, max(1, int(spacing / 3)))
        cv2.rectangle(tex, p0, p1, (30, 75, 40), thickness=max(1, int(1.5 / res)))
    low = rng.normal(1.0, 0.08, size=(max(2, rows // 64), max(2, cols // 64), 1)).astype(np.float32)
    low = cv2.resize(low, (cols, rows), interpolation=cv2.INTER_CUBIC)[..., None]
    return np.clip(tex.astype(np.float32) * low, 0, 255).astype(np.uint8)


def _draw_water(
    tex: np.ndarray,
    rng: np.random.Generator,
    grid: _Grid,
    bounds: tuple[float, float, float, float],
    n_water: int,
    keep_clear_ne_m: list[np.ndarray],
) -> None:
    """Lakes with a sandy shore, each placed clear of every path (20 tries, else left out)."""
    n_min, e_min, n_max, e_max = bounds
    for _ in range(n_water):
        for _attempt in range(20):
            center = np.array([rng.uniform(n_min, n_max), rng.uniform(e_min, e_max)])
            radius = float(rng.uniform(15.0, 45.0))
            if _dist_to_polylines(center, keep_clear_ne_m) > radius * 1.6 + 10:
                break
        else:
            continue
        ang = np.sort(rng.uniform(0, 2 * math.pi, 14))
        rad = radius * rng.uniform(0.65, 1.0, 14)
        poly = center + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        shore = center + np.column_stack([(rad + 3.0) * np.cos(ang), (rad + 3.0) * np.sin(ang)])
        cv2.fillPoly(tex, [grid.ipx(shore)], (120, 170, 190), lineType=cv2.LINE_AA, shift=2)
        cv2.fillPoly(tex, [grid.ipx(poly)], (110, 80, 40), lineType=cv2.LINE_AA, shift=2)


def _extra_roads(
    rng: np.random.Generator, bounds: tuple[float, float, float, float], n_roads: int
) -> list[np.ndarray]:
    """Straight roads right across the area (west-east or north-south)."""
    n_min, e_min, n_max, e_max = bounds
    extra = []
    for _ in range(n_roads):
        a = np.array([rng.uniform(n_min, n_max), e_min])
        b = np.array([rng.uniform(n_min, n_max), e_max])
        if rng.random() < 0.5:
            a, b = np.array([n_min, rng.uniform(e_min, e_max)]), np.array([n_max, rng.uniform(e_min, e_max)])
        extra.append(np.stack([a, b]))
    return extra


def _draw_road(tex: np.ndarray, grid: _Grid, pl: np.ndarray, width_m: float) -> None:
    """A tarmac road with a darker edge and a dashed centre line (dashes 3 m long every 9 m)."""
    res = grid.res_m
    pts = grid.ipx(pl)
    cv2.polylines(tex, [pts], False, (70, 75, 78), max(1, int(width_m / res)), cv2.LINE_AA, shift=2)
    cv2.polylines(tex, [pts], False, (95, 98, 100), max(1, int((width_m - 0.6) / res)), cv2.LINE_AA, shift=2)
    seg = np.hypot(*np.diff(pl, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    for d0 in np.arange(0.0, s[-1] - 3.0, 9.0):
        ss = np.linspace(d0, d0 + 3.0, 4)
        dash = np.column_stack([np.interp(ss, s, pl[:, 0]), np.interp(ss, s, pl[:, 1])])
        cv2.polylines(
            tex, [grid.ipx(dash)], False, (225, 230, 230), max(1, int(0.15 / res)), cv2.LINE_AA, shift=2
        )


def tileable_noise(
    rng: np.random.Generator, period_px: int, sigmas_px: tuple[float, ...], pad: int
) -> list[np.ndarray]:
    """One seeded white-noise tile blurred at each of ``sigmas_px`` with wrap-around (so that it tiles),
    each normalised to unit standard deviation (float32, ``period_px`` square)."""
    d = np.pad(rng.normal(0.0, 1.0, size=(period_px, period_px)).astype(np.float32), pad, mode="wrap")
    out = []
    for sigma in sigmas_px:
        f = cv2.GaussianBlur(d, (0, 0), sigma)[pad:-pad, pad:-pad]
        f /= f.std() + 1e-6
        out.append(f)
    return out


def _detail_tile(rng: np.random.Generator) -> np.ndarray:
    """The fine detail layer (128 = neutral): fine grain plus mid-scale blotches, DETAIL_REPEATS^2 periods."""
    fine, mid = tileable_noise(rng, DETAIL_PERIOD_PX, (0.8, 5.0), pad=32)
    tile = np.clip(128.0 + 6.0 * fine + 7.0 * mid, 0, 255).astype(np.uint8)
    return np.tile(tile, (DETAIL_REPEATS, DETAIL_REPEATS))


def build_ground_texture(
    spec: GroundSpec,
    roads_ne_m: list[np.ndarray],
    footpaths_ne_m: list[np.ndarray],
    keep_clear_ne_m: list[np.ndarray],
    seed: int,
) -> GroundTexture:
    """Generate the seeded ground texture covering every path plus ``spec.margin_m``."""
    rng = np.random.default_rng([seed, 0x6E0])
    allpts = np.vstack([*roads_ne_m, *footpaths_ne_m, *keep_clear_ne_m, np.zeros((1, 2))])
    n_min, e_min = allpts.min(axis=0) - spec.margin_m
    n_max, e_max = allpts.max(axis=0) + spec.margin_m
    bounds = (n_min, e_min, n_max, e_max)
    res = max(
        spec.texture_res_m, (n_max - n_min) / spec.max_texture_px, (e_max - e_min) / spec.max_texture_px
    )
    rows = math.ceil((n_max - n_min) / res)
    cols = math.ceil((e_max - e_min) / res)
    grid = _Grid(n_max, e_min, res)

    tex = _fields(rng, rows, cols, res)
    _draw_water(tex, rng, grid, bounds, spec.n_water, [*roads_ne_m, *footpaths_ne_m, *keep_clear_ne_m])
    for pl in [*_extra_roads(rng, bounds, spec.n_extra_roads), *roads_ne_m]:
        _draw_road(tex, grid, pl, spec.road_width_m)
    for pl in footpaths_ne_m:
        width = max(1, int(spec.footpath_width_m / res))
        cv2.polylines(tex, [grid.ipx(pl)], False, (120, 165, 185), width, cv2.LINE_AA, shift=2)

    # fine per-texel grain
    grain = rng.integers(-6, 7, size=(rows, cols, 1), dtype=np.int16)
    tex = np.clip(tex.astype(np.int16) + grain, 0, 255).astype(np.uint8)

    levels = [tex]
    while min(levels[-1].shape[:2]) > 64 and len(levels) < 6:
        levels.append(cv2.pyrDown(levels[-1]))
    detail = _detail_tile(rng) if spec.detail else None
    border = tuple(int(v) for v in np.median(levels[-1].reshape(-1, 3), axis=0))
    return GroundTexture(tuple(levels), float(n_max), float(e_min), float(res), detail, 0.05, border)
