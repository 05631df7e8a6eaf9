"""CPU renderer of the synthetic gimbal camera (numpy + OpenCV only).

Per frame:

1. the flat ground: a precomputed, seeded ground texture (fields with crop rows and hedges, water with
   shores, roads with markings under every car path, footpaths under people) mapped into the image with
   the ground-plane homography (``cv2.warpPerspective``), from a mip level chosen for the view (at half
   resolution when the texture is magnified), times a fine tiled detail layer and drifting cloud
   shadows (single-channel warps, combined before one colour multiply);
2. the sky above the horizon line;
3. sun shadows of every object (darkened ground polygons);
4. the objects as textured 3D bodies: each is a set of boxes whose faces are clipped against the near
   plane, back-face culled, sorted far to near (painter's order) and filled with Lambert shading from
   the sun (``cv2.fillConvexPoly``);
5. global lighting changes (slow brightness and colour-temperature drift), folded into the ground
   modulation and the sky and body colours (no extra full-frame pass);
6. motion blur along the image motion of the camera during the exposure (when the pose at the start of
   the exposure is given);
7. sensor noise (a seeded bank of noise fields picked per frame) and optional JPEG artefacts.

Everything random is drawn from the world seed and the exposure time, so the same (scenario, seed, time,
pose) gives a bit-identical image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from companion.wire import CameraIntrinsics
from flight_sim.scene.camera import (
    NEAR_PLANE_M,
    CameraPose,
    ground_homography,
    project_points,
)
from flight_sim.scene.scenarios import GroundSpec, LightingSpec, OccluderSpec

__all__ = [
    "Body",
    "GroundTexture",
    "Renderer",
    "bodies_faces",
    "body_faces",
    "box_corners",
    "build_ground_texture",
    "occluder_body",
]

# faces of a box whose corners are indexed by bits (x: 1, y: 2, z: 4); each face ordered as a loop
_FACES = (
    ((0, 2, 6, 4), (-1.0, 0.0, 0.0)),  # back (x0)
    ((1, 5, 7, 3), (1.0, 0.0, 0.0)),  # front (x1)
    ((0, 4, 5, 1), (0.0, -1.0, 0.0)),  # left (y0)
    ((2, 3, 7, 6), (0.0, 1.0, 0.0)),  # right (y1)
    ((0, 1, 3, 2), (0.0, 0.0, -1.0)),  # top (z0, up)
    ((4, 6, 7, 5), (0.0, 0.0, 1.0)),  # bottom (z1)
)
_FACE_IDX = np.array([f[0] for f in _FACES])  # (6, 4) corner indices
_FACE_N = np.array([f[1] for f in _FACES])  # (6, 3) normal in the box's local axes
#: the 12 edges of a box (pairs of corner indices)
BOX_EDGES = tuple((a, a | bit) for a in range(8) for bit in (1, 2, 4) if not a & bit)


def box_corners(
    center_ne_m: tuple[float, float],
    ground_down_m: float,
    yaw_deg: float,
    extent: tuple[float, float, float, float, float, float],
) -> np.ndarray:
    """8x3 NED corners of a box given in a local frame (x forward, y right, z down) placed at a ground point."""
    x0, x1, y0, y1, z0, z1 = extent
    idx = np.arange(8)
    local = np.column_stack(
        [np.where(idx & 1, x1, x0), np.where(idx & 2, y1, y0), np.where(idx & 4, z1, z0)]
    ).astype(np.float64)
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ rot.T + np.array([center_ne_m[0], center_ne_m[1], ground_down_m])


_CORNER_BITS = np.array([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], dtype=bool)  # (8, 3)


def boxes_corners(
    center_ne_m: tuple[float, float], ground_down_m: float, yaw_deg: float, extents: np.ndarray
) -> np.ndarray:
    """(P, 8, 3) NED corners of P boxes given as rows ``(x0, x1, y0, y1, z0, z1)`` in one local frame."""
    ext = np.asarray(extents, dtype=np.float64).reshape(-1, 3, 2)  # (P, axis, lo/hi)
    local = np.where(_CORNER_BITS[None], ext[:, None, :, 1], ext[:, None, :, 0])  # (P, 8, 3)
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ rot.T + np.array([center_ne_m[0], center_ne_m[1], ground_down_m])


@dataclass(frozen=True)
class Body:
    """A drawable object: boxes (8x3 NED corners each), one colour per box."""

    boxes: tuple[np.ndarray, ...]
    colors: tuple[tuple[int, int, int], ...]
    casts_shadow: bool = True
    corners: np.ndarray = field(init=False, repr=False, compare=False)  # (B, 8, 3)
    center_ned_m: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.boxes) != len(self.colors) or not len(self.boxes):
            raise ValueError(f"Body: {len(self.boxes)} boxes but {len(self.colors)} colours")
        if isinstance(self.boxes, np.ndarray):
            corners = np.asarray(self.boxes, dtype=np.float64).reshape(-1, 8, 3)
        else:
            corners = np.stack([np.asarray(b, dtype=np.float64).reshape(8, 3) for b in self.boxes])
        object.__setattr__(self, "corners", corners)
        object.__setattr__(self, "center_ned_m", corners.reshape(-1, 3).mean(axis=0))


def occluder_body(spec: OccluderSpec, seed: int) -> Body:
    rng = np.random.default_rng([seed, int(abs(spec.north_m) * 100), int(abs(spec.east_m) * 100)])
    c = (spec.north_m, spec.east_m)
    if spec.kind == "tree":
        trunk_r = max(0.15, 0.04 * spec.length_m)
        trunk = box_corners(
            c, 0.0, spec.yaw_deg, (-trunk_r, trunk_r, -trunk_r, trunk_r, -spec.canopy_base_m - 0.5, 0.0)
        )
        L, W = spec.length_m / 2, spec.width_m / 2
        green = (int(rng.integers(30, 60)), int(rng.integers(90, 130)), int(rng.integers(40, 70)))
        # two stacked, turned canopy boxes read as a rounded crown
        lower = box_corners(c, 0.0, spec.yaw_deg, (-L, L, -W, W, -spec.height_m * 0.85, -spec.canopy_base_m))
        top = box_corners(
            c,
            0.0,
            spec.yaw_deg + 45.0,
            (-0.7 * L, 0.7 * L, -0.7 * W, 0.7 * W, -spec.height_m, -spec.height_m * 0.7),
        )
        return Body((trunk, lower, top), ((40, 60, 90), green, tuple(min(255, g + 15) for g in green)))
    L, W = spec.length_m / 2, spec.width_m / 2
    wall = tuple(int(v) for v in rng.integers(120, 200, size=3))
    roof = tuple(int(v) for v in rng.integers(60, 110, size=3))
    body = box_corners(c, 0.0, spec.yaw_deg, (-L, L, -W, W, -spec.height_m, 0.0))
    cap = box_corners(
        c, 0.0, spec.yaw_deg, (-0.9 * L, 0.9 * L, -0.9 * W, 0.9 * W, -spec.height_m - 0.6, -spec.height_m)
    )
    return Body((body, cap), (wall, roof))


# ---------------------------------------------------------------------------------------------- ground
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
    res = max(
        spec.texture_res_m, (n_max - n_min) / spec.max_texture_px, (e_max - e_min) / spec.max_texture_px
    )
    rows = math.ceil((n_max - n_min) / res)
    cols = math.ceil((e_max - e_min) / res)
    tex = np.empty((rows, cols, 3), np.uint8)

    def px(ne: np.ndarray) -> np.ndarray:
        ne = np.asarray(ne, dtype=np.float64).reshape(-1, 2)
        return np.column_stack([(ne[:, 1] - e_min) / res, (n_max - ne[:, 0]) / res])

    def ipx(ne: np.ndarray, shift: int = 2) -> np.ndarray:
        return np.round(px(ne) * (1 << shift)).astype(np.int32)

    # fields: a recursive split of the area, each with a colour, crop rows and a hedge border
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
    # low-frequency brightness variation
    low = rng.normal(1.0, 0.08, size=(max(2, rows // 64), max(2, cols // 64), 1)).astype(np.float32)
    low = cv2.resize(low, (cols, rows), interpolation=cv2.INTER_CUBIC)[..., None]
    tex = np.clip(tex.astype(np.float32) * low, 0, 255).astype(np.uint8)

    # water: lakes kept clear of every path, with a sandy shore
    for _ in range(spec.n_water):
        for _attempt in range(20):
            center = np.array([rng.uniform(n_min, n_max), rng.uniform(e_min, e_max)])
            radius = float(rng.uniform(15.0, 45.0))
            if (
                _dist_to_polylines(center, [*roads_ne_m, *footpaths_ne_m, *keep_clear_ne_m])
                > radius * 1.6 + 10
            ):
                break
        else:
            continue
        ang = np.sort(rng.uniform(0, 2 * math.pi, 14))
        rad = radius * rng.uniform(0.65, 1.0, 14)
        poly = center + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        shore = center + np.column_stack([(rad + 3.0) * np.cos(ang), (rad + 3.0) * np.sin(ang)])
        cv2.fillPoly(tex, [ipx(shore)], (120, 170, 190), lineType=cv2.LINE_AA, shift=2)
        cv2.fillPoly(tex, [ipx(poly)], (110, 80, 40), lineType=cv2.LINE_AA, shift=2)

    # extra straight roads across the area
    extra = []
    for _ in range(spec.n_extra_roads):
        a = np.array([rng.uniform(n_min, n_max), e_min])
        b = np.array([rng.uniform(n_min, n_max), e_max])
        if rng.random() < 0.5:
            a, b = np.array([n_min, rng.uniform(e_min, e_max)]), np.array([n_max, rng.uniform(e_min, e_max)])
        extra.append(np.stack([a, b]))

    def draw_road(pl: np.ndarray, width_m: float, marking: bool) -> None:
        pts = ipx(pl)
        cv2.polylines(tex, [pts], False, (70, 75, 78), max(1, int(width_m / res)), cv2.LINE_AA, shift=2)
        cv2.polylines(
            tex, [pts], False, (95, 98, 100), max(1, int((width_m - 0.6) / res)), cv2.LINE_AA, shift=2
        )
        if not marking:
            return
        seg = np.hypot(*np.diff(pl, axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        for d0 in np.arange(0.0, s[-1] - 3.0, 9.0):  # dashes 3 m long every 9 m
            ss = np.linspace(d0, d0 + 3.0, 4)
            dash = np.column_stack([np.interp(ss, s, pl[:, 0]), np.interp(ss, s, pl[:, 1])])
            cv2.polylines(
                tex, [ipx(dash)], False, (225, 230, 230), max(1, int(0.15 / res)), cv2.LINE_AA, shift=2
            )

    for pl in extra:
        draw_road(pl, spec.road_width_m, True)
    for pl in roads_ne_m:
        draw_road(pl, spec.road_width_m, True)
    for pl in footpaths_ne_m:
        cv2.polylines(
            tex,
            [ipx(pl)],
            False,
            (120, 165, 185),
            max(1, int(spec.footpath_width_m / res)),
            cv2.LINE_AA,
            shift=2,
        )

    # fine per-texel grain
    grain = rng.integers(-6, 7, size=(rows, cols, 1), dtype=np.int16)
    tex = np.clip(tex.astype(np.int16) + grain, 0, 255).astype(np.uint8)

    levels = [tex]
    while min(levels[-1].shape[:2]) > 64 and len(levels) < 6:
        levels.append(cv2.pyrDown(levels[-1]))

    detail = None
    detail_res = 0.05
    if spec.detail:
        pad = 32
        d = np.pad(
            rng.normal(0.0, 1.0, size=(DETAIL_PERIOD_PX, DETAIL_PERIOD_PX)).astype(np.float32),
            pad,
            mode="wrap",
        )
        fine = cv2.GaussianBlur(d, (0, 0), 0.8)[pad:-pad, pad:-pad]  # blurred with wrap-around: tileable
        mid = cv2.GaussianBlur(d, (0, 0), 5.0)[pad:-pad, pad:-pad]
        fine /= fine.std() + 1e-6
        mid /= mid.std() + 1e-6
        tile = np.clip(128.0 + 6.0 * fine + 7.0 * mid, 0, 255).astype(np.uint8)
        detail = np.tile(tile, (DETAIL_REPEATS, DETAIL_REPEATS))
    border = tuple(int(v) for v in np.median(levels[-1].reshape(-1, 3), axis=0))
    return GroundTexture(tuple(levels), float(n_max), float(e_min), float(res), detail, detail_res, border)


# --------------------------------------------------------------------------------------------- renderer
CLOUD_RES_M = 2.0  # metres per cloud-map texel
SHADOW_FACTOR = 0.55  # ground brightness in a body's sun shadow


def _cloud_map(rng: np.random.Generator, strength: float, period_px: int = 256) -> np.ndarray:
    """A tileable cloud-shadow map (255 = sunlit, 255 * (1 - strength) = full shadow), 3x3 periods stored."""
    pad = 64
    d = np.pad(rng.normal(0.0, 1.0, size=(period_px, period_px)).astype(np.float32), pad, mode="wrap")
    field_ = cv2.GaussianBlur(d, (0, 0), 14.0)[pad:-pad, pad:-pad]
    field_ /= field_.std() + 1e-6
    cover = np.clip((field_ - 0.3) * 1.5, 0.0, 1.0)  # about a third of the sky is cloud, soft edges
    tile = np.clip(255.0 * (1.0 - strength * cover), 0, 255).astype(np.uint8)
    return np.tile(tile, (3, 3))


def _clip_near(poly_cam: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman clip of a 3D polygon (camera coordinates) to z >= NEAR_PLANE_M."""
    out = []
    n = len(poly_cam)
    for i in range(n):
        a, b = poly_cam[i], poly_cam[(i + 1) % n]
        ina, inb = a[2] >= NEAR_PLANE_M, b[2] >= NEAR_PLANE_M
        if ina:
            out.append(a)
        if ina != inb:
            t = (NEAR_PLANE_M - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.asarray(out).reshape(-1, 3)


def _to_px(cam_pts: np.ndarray, intr: CameraIntrinsics) -> np.ndarray:
    z = cam_pts[:, 2]
    return np.column_stack(
        [intr.fx_px * cam_pts[:, 0] / z + intr.cx_px, intr.fy_px * cam_pts[:, 1] / z + intr.cy_px]
    )


_SHIFT = 4
_LIM = 2.0**26 / (1 << _SHIFT)  # keep fixed-point coordinates well inside int32


def _fixed(px: np.ndarray) -> np.ndarray:
    return np.round(np.clip(px, -_LIM, _LIM) * (1 << _SHIFT)).astype(np.int32)


def body_faces(
    pose: CameraPose,
    intr: CameraIntrinsics,
    body: Body,
    to_sun: np.ndarray | None = None,
    ambient: float = 1.0,
    gains: tuple[float, float, float] = (1.0, 1.0, 1.0),
) -> list[tuple[float, np.ndarray, tuple[int, int, int]]]:
    """Visible, near-clipped, shaded faces of a body as (distance, Nx2 pixel polygon, colour).

    Faces turned away from the camera or entirely off the image are culled; ``to_sun`` (unit vector
    towards the sun, NED) and ``ambient`` give Lambert shading (no sun: unshaded colours); ``gains`` are
    the scene's per-channel (B, G, R) light gains.
    """
    return bodies_faces(pose, intr, [body], to_sun, ambient, gains)[0]


def bodies_faces(
    pose: CameraPose,
    intr: CameraIntrinsics,
    bodies: list[Body],
    to_sun: np.ndarray | None = None,
    ambient: float = 1.0,
    gains: tuple[float, float, float] = (1.0, 1.0, 1.0),
) -> list[list[tuple[float, np.ndarray, tuple[int, int, int]]]]:
    """:func:`body_faces` for many bodies at once (one vectorised pass over all their boxes)."""
    out: list[list[tuple[float, np.ndarray, tuple[int, int, int]]]] = [[] for _ in bodies]
    if not bodies:
        return out
    corners = np.concatenate([b.corners for b in bodies])  # (B, 8, 3)
    owner = np.concatenate([np.full(len(b.corners), i) for i, b in enumerate(bodies)])
    c = pose.position_ned_m
    cam = (corners - c) @ pose.world_to_optical.T  # (B, 8, 3)
    axes = np.stack(
        [corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0], corners[:, 4] - corners[:, 0]], 1
    )
    axes /= np.linalg.norm(axes, axis=2, keepdims=True)
    normals = np.einsum("fk,bkj->bfj", _FACE_N, axes)  # (B, 6, 3)
    fc = corners[:, _FACE_IDX].mean(axis=2)  # (B, 6, 3) face centres
    to_cam = c - fc
    front = np.einsum("bfj,bfj->bf", normals, to_cam) > 0
    fcam = cam[:, _FACE_IDX]  # (B, 6, 4, 3)
    zin = fcam[..., 2] >= NEAR_PLANE_M
    with np.errstate(divide="ignore", invalid="ignore"):
        zs = np.where(zin, fcam[..., 2], 1.0)
        px = np.stack(
            [intr.fx_px * fcam[..., 0] / zs + intr.cx_px, intr.fy_px * fcam[..., 1] / zs + intr.cy_px],
            axis=-1,
        )  # (B, 6, 4, 2), valid where the whole face is in front
    allin = zin.all(axis=2)
    off = (
        (px[..., 0].max(axis=2) < 0)
        | (px[..., 1].max(axis=2) < 0)
        | (px[..., 0].min(axis=2) > intr.width_px)
        | (px[..., 1].min(axis=2) > intr.height_px)
    )
    use = front & zin.any(axis=2) & ~(allin & off)
    if not np.any(use):
        return out
    dist = np.linalg.norm(to_cam, axis=2)
    if to_sun is None:
        shade = np.ones(use.shape)
    else:
        shade = ambient + (1.0 - ambient) * np.maximum(0.0, normals @ to_sun)
    colors = np.concatenate([np.asarray(b.colors, dtype=np.float64) for b in bodies]) * np.asarray(gains)
    cols = np.minimum(255.0, colors[:, None, :] * shade[..., None]).astype(int)  # (B, 6, 3)
    for b, f in zip(*np.nonzero(use)):
        if allin[b, f]:
            poly_px = px[b, f]
        else:
            poly = _clip_near(fcam[b, f])
            if len(poly) < 3:
                continue
            poly_px = _to_px(poly, intr)
        col = cols[b, f]
        out[owner[b]].append((float(dist[b, f]), poly_px, (int(col[0]), int(col[1]), int(col[2]))))
    return out


class Renderer:
    """Renders frames of one world (ground texture, bodies, lighting) for a camera."""

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        ground: GroundTexture,
        lighting: LightingSpec,
        sky_bgr: tuple[int, int, int],
        seed: int,
        noise_std: float,
        exposure_s: float,
        motion_blur: bool,
        jpeg_quality: int,
        n_noise: int = 8,
    ) -> None:
        self.intr = intrinsics
        self.ground = ground
        self.lighting = lighting
        self.sky_bgr = sky_bgr
        self.seed = seed
        self.exposure_s = exposure_s
        self.motion_blur = motion_blur
        self.jpeg_quality = jpeg_quality
        el, az = math.radians(lighting.sun_elevation_deg), math.radians(lighting.sun_azimuth_deg)
        self.to_sun = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)])
        rng = np.random.default_rng([seed, 0x401])
        self._light_phase = rng.uniform(0, 2 * math.pi, size=3)
        shape = (intrinsics.height_px, intrinsics.width_px, 3)
        self._noise: list[tuple[np.ndarray, np.ndarray]] = []
        if noise_std > 0:
            for _ in range(n_noise):
                z = rng.normal(0.0, noise_std, size=shape)
                self._noise.append(
                    (np.clip(z, 0, 255).astype(np.uint8), np.clip(-z, 0, 255).astype(np.uint8))
                )
        self._kernels: dict[tuple[int, int], np.ndarray] = {}
        self._clouds = _cloud_map(rng, lighting.cloud_shadow) if lighting.cloud_shadow > 0 else None

    # -- lighting -------------------------------------------------------------------------------------
    def light_gains(self, t_s: float) -> tuple[float, float, float]:
        """Per-channel (B, G, R) brightness gains at time ``t_s`` (slow clouds + colour temperature)."""
        li = self.lighting
        w = 2 * math.pi / li.variation_period_s
        p = self._light_phase
        g = 1.0 + li.gain_variation * (
            0.65 * math.sin(w * t_s + p[0]) + 0.35 * math.sin(2.7 * w * t_s + p[1])
        )
        tint = li.tint_variation * math.sin(0.5 * w * t_s + p[2])
        return g * (1.0 + tint), g, g * (1.0 - tint)

    # -- layers ---------------------------------------------------------------------------------------
    def _cloud_shadows(self, h_img: np.ndarray, t_s: float, centre_ne_m: tuple[float, float]) -> np.ndarray:
        """Cloud shadows drifting with the wind as a full-size single-channel map (255 = sunlit).

        Warped at quarter resolution (shadows are soft) and upsampled.
        """
        intr = self.intr
        r = CLOUD_RES_M
        period = self._clouds.shape[0] // 3
        # the pattern moved by the drift: ground point p shows pattern(p - drift * t)
        dn, de = (np.asarray(self.lighting.cloud_drift_ne_m_s) * t_s).tolist()
        col0 = (centre_ne_m[1] - de) / r
        row0 = -(centre_ne_m[0] - dn) / r
        # whole periods so that the view centre lands in the middle period of the stored 3x3 tile
        sc_, sr_ = period * (1 - math.floor(col0 / period)), period * (1 - math.floor(row0 / period))
        c_from_g = np.array([[0.0, 1.0 / r, -de / r + sc_], [-1.0 / r, 0.0, dn / r + sr_], [0.0, 0.0, 1.0]])
        q = (intr.width_px // 4, intr.height_px // 4)
        sc = np.diag([q[0] / intr.width_px, q[1] / intr.height_px, 1.0])
        small = cv2.warpPerspective(
            self._clouds, sc @ h_img @ np.linalg.inv(c_from_g), q, flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT, borderValue=255,
        )  # fmt: skip
        return cv2.resize(small, (intr.width_px, intr.height_px), interpolation=cv2.INTER_LINEAR)

    def _draw_ground(self, pose: CameraPose, t_s: float = 0.0) -> np.ndarray:
        intr = self.intr
        h_img = ground_homography(pose, intr)
        # pick the mip level whose texel matches the ground footprint of a pixel at the image centre
        centre = np.linalg.solve(h_img, np.array([intr.cx_px, intr.cy_px, 1.0]))
        fp = 1.0
        n0 = e0 = 0.0
        if centre[2] != 0:
            n0, e0 = centre[0] / centre[2], centre[1] / centre[2]
            q = h_img @ np.array([n0 + 1.0, e0, 1.0])
            r = h_img @ np.array([n0, e0 + 1.0, 1.0])
            p0 = np.array([intr.cx_px, intr.cy_px])
            if q[2] > 0 and r[2] > 0:
                pxm = max(np.hypot(*(q[:2] / q[2] - p0)), np.hypot(*(r[:2] / r[2] - p0)))
                fp = 1.0 / max(pxm, 1e-9)  # metres per pixel
        g = self.ground
        level = int(np.clip(math.floor(math.log2(max(fp / g.res_m, 1.0))), 0, len(g.levels) - 1))
        size = (intr.width_px, intr.height_px)
        h_tex = h_img @ np.linalg.inv(g.tex_from_ground(level))
        gains = self.light_gains(t_s)
        # BORDER_CONSTANT is OpenCV's fast path (reflect/wrap borders cost 2-5x per frame)
        border = dict(borderMode=cv2.BORDER_CONSTANT, borderValue=g.border_bgr)
        if fp * 2.0 <= g.res_m * (2**level):
            # the texture is magnified at least 2x: warp at half resolution and upsample (4x fewer samples)
            half = (intr.width_px // 2, intr.height_px // 2)
            sc = np.diag([half[0] / intr.width_px, half[1] / intr.height_px, 1.0])
            small = cv2.warpPerspective(g.levels[level], sc @ h_tex, half, flags=cv2.INTER_LINEAR, **border)
            # the scene's light gains on a quarter of the pixels
            img = cv2.resize(cv2.multiply(small, (*gains, 0.0)), size, interpolation=cv2.INTER_LINEAR)
        else:
            img = cv2.multiply(
                cv2.warpPerspective(g.levels[level], h_tex, size, flags=cv2.INTER_LINEAR, **border),
                (*gains, 0.0),
            )
        if g.detail is not None and fp < 4 * g.detail_res_m:
            # the detail tile repeats every DETAIL_PERIOD_PX texels; shift it by whole periods so that the ground
            # point at the image centre lands in its middle (beyond its edges: neutral, i.e. no detail)
            t_from_g = g.detail_from_ground()
            cpx = t_from_g @ np.array([n0, e0, 1.0])
            period = DETAIL_PERIOD_PX
            half_tile = g.detail.shape[0] // 2
            shift = np.array(
                [half_tile - period * round(cpx[0] / period), half_tile - period * round(cpx[1] / period)]
            )
            t_from_g = np.array([[1.0, 0.0, shift[0]], [0.0, 1.0, shift[1]], [0.0, 0.0, 1.0]]) @ t_from_g
            h_det = h_img @ np.linalg.inv(t_from_g)
            det = cv2.warpPerspective(
                g.detail,
                h_det,
                size,
                flags=cv2.INTER_NEAREST,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=128,
            )
        else:
            det = None
        # one colour multiply for detail and cloud shadows together (single-channel products first, 128 = neutral)
        clouds = self._cloud_shadows(h_img, t_s, (n0, e0)) if self._clouds is not None else None
        if det is not None and clouds is not None:
            mod = cv2.multiply(det, clouds, scale=1.0 / 255.0)
        elif clouds is not None:
            mod = cv2.multiply(clouds, 128.0 / 255.0)
        else:
            mod = det
        if mod is not None:
            img = cv2.multiply(img, cv2.cvtColor(mod, cv2.COLOR_GRAY2BGR), scale=1.0 / 128.0)
        self._draw_sky(img, pose, gains)
        return img

    def _draw_sky(
        self, img: np.ndarray, pose: CameraPose, gains: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ) -> None:
        intr = self.intr
        kinv = np.array(
            [
                [1 / intr.fx_px, 0, -intr.cx_px / intr.fx_px],
                [0, 1 / intr.fy_px, -intr.cy_px / intr.fy_px],
                [0, 0, 1],
            ]
        )
        down_cam = pose.world_to_optical @ np.array([0.0, 0.0, 1.0])
        line = kinv.T @ down_cam  # l . (u, v, 1) > 0 on the ground side
        # horizon margin: a pixel whose ray is within ~0.3 deg of horizontal counts as sky
        w, h = intr.width_px, intr.height_px
        corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=np.float64)
        vals = corners @ line[:2] + line[2] - 0.005 * np.linalg.norm(line[:2]) * intr.fx_px
        if np.all(vals > 0):
            return
        poly = []
        for i in range(4):
            a, b, va, vb = corners[i], corners[(i + 1) % 4], vals[i], vals[(i + 1) % 4]
            if va <= 0:
                poly.append(a)
            if (va <= 0) != (vb <= 0):
                poly.append(a + (va / (va - vb)) * (b - a))
        if len(poly) >= 3:
            sky = tuple(min(255, round(c * g)) for c, g in zip(self.sky_bgr, gains))
            cv2.fillConvexPoly(img, _fixed(np.asarray(poly)), sky, cv2.LINE_8, _SHIFT)

    def _shadow_hull(self, pose: CameraPose, body: Body) -> np.ndarray | None:
        """Image polygon of a body's sun shadow on the ground (convex hull), or None."""
        if not body.casts_shadow or self.to_sun[2] >= -1e-3:
            return None
        pts = body.corners.reshape(-1, 3)
        height = -pts[:, 2]
        ground = pts + (height / -self.to_sun[2])[:, None] * -self.to_sun
        ground[:, 2] = 0.0
        uv, in_front = project_points(pose, self.intr, ground)
        if not np.all(in_front):
            return None
        hull = cv2.convexHull(uv.astype(np.float32)).reshape(-1, 2)
        w, h = self.intr.width_px, self.intr.height_px
        if hull[:, 0].max() < 0 or hull[:, 1].max() < 0 or hull[:, 0].min() > w or hull[:, 1].min() > h:
            return None
        return hull

    def _shadows(self, img: np.ndarray, pose: CameraPose, bodies: list[Body]) -> None:
        """Darken the ground under every body's shadow (one mask over the shadows' joint bounding box)."""
        hulls = [hh for hh in (self._shadow_hull(pose, b) for b in bodies) if hh is not None]
        if not hulls:
            return
        allp = np.vstack(hulls)
        h, w = img.shape[:2]
        x0, y0 = (max(0, int(v)) for v in np.floor(allp.min(axis=0)))
        x1, y1 = min(w, int(np.ceil(allp[:, 0].max())) + 1), min(h, int(np.ceil(allp[:, 1].max())) + 1)
        if x1 <= x0 or y1 <= y0:
            return
        roi = img[y0:y1, x0:x1]
        mask = np.zeros(roi.shape[:2], np.uint8)
        for hull in hulls:
            cv2.fillConvexPoly(mask, _fixed(hull - (x0, y0)), 255, cv2.LINE_8, _SHIFT)
        dark = cv2.multiply(roi, (SHADOW_FACTOR, SHADOW_FACTOR, SHADOW_FACTOR, 0.0))
        cv2.copyTo(dark, mask, roi)

    def body_faces(
        self, pose: CameraPose, body: Body, gains: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ) -> list[tuple[float, np.ndarray, tuple[int, int, int]]]:
        return body_faces(pose, self.intr, body, self.to_sun, self.lighting.ambient, gains)

    def _draw_bodies(
        self,
        img: np.ndarray,
        pose: CameraPose,
        bodies: list[Body],
        gains: tuple[float, float, float] = (1.0, 1.0, 1.0),
    ) -> None:
        """Painter's algorithm: bodies far to near, each body's faces far to near."""
        cam_pos = pose.position_ned_m
        faces = bodies_faces(pose, self.intr, bodies, self.to_sun, self.lighting.ambient, gains)
        order = sorted(
            range(len(bodies)), key=lambda i: -float(np.linalg.norm(bodies[i].center_ned_m - cam_pos))
        )
        for i in order:
            for _, poly, col in sorted(faces[i], key=lambda f: -f[0]):
                cv2.fillConvexPoly(img, _fixed(poly), col, cv2.LINE_AA, _SHIFT)

    def _blur(self, img: np.ndarray, pose: CameraPose, pose_start: CameraPose) -> np.ndarray:
        """Blur along the image motion of the scene point at the image centre during the exposure."""
        intr = self.intr
        h_now = ground_homography(pose, intr)
        h_start = ground_homography(pose_start, intr)
        c = np.linalg.solve(h_now, np.array([intr.cx_px, intr.cy_px, 1.0]))
        if c[2] == 0:
            return img
        p = h_start @ c
        if p[2] == 0:
            return img
        d = p[:2] / p[2] - np.array([intr.cx_px, intr.cy_px])
        length = float(np.hypot(*d))
        if not math.isfinite(length) or length < 1.5:
            return img
        k = int(min(31, round(length)))
        ang = round(math.degrees(math.atan2(d[1], d[0])) / 5.0) % 36  # 5-degree bins, 0..180
        kern = self._kernels.get((k, ang))
        if kern is None:
            size = k | 1
            kern = np.zeros((size, size), np.float32)
            a = math.radians(ang * 5.0)
            half = (k - 1) / 2.0
            cx = cy = size // 2
            p0 = (cx - half * math.cos(a), cy - half * math.sin(a))
            p1 = (cx + half * math.cos(a), cy + half * math.sin(a))
            cv2.line(
                kern,
                (round(p0[0] * 16), round(p0[1] * 16)),
                (round(p1[0] * 16), round(p1[1] * 16)),
                1.0,
                1,
                cv2.LINE_AA,
                4,
            )
            kern /= kern.sum()
            self._kernels[(k, ang)] = kern
        return cv2.filter2D(img, -1, kern, borderType=cv2.BORDER_REFLECT)

    def post(
        self, img: np.ndarray, pose: CameraPose, t_s: float, pose_exposure_start: CameraPose | None = None
    ) -> np.ndarray:
        """Image formation after the scene: motion blur, sensor noise, compression.

        (The light gains are applied while drawing: ground modulation, sky and body colours.)
        """
        if self.motion_blur and pose_exposure_start is not None and self.exposure_s > 0:
            img = self._blur(img, pose, pose_exposure_start)
        if self._noise:
            rng = np.random.default_rng([self.seed, round(t_s * 1e9) & 0xFFFFFFFFFFFF])
            a, b = rng.integers(len(self._noise), size=2)
            img = cv2.subtract(cv2.add(img, self._noise[a][0]), self._noise[b][1])
        if self.jpeg_quality > 0:
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(self.jpeg_quality)])
            if not ok:
                raise RuntimeError("JPEG encoding failed")
            img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        return img

    def render(
        self,
        pose: CameraPose,
        t_s: float,
        bodies: list[Body],
        pose_exposure_start: CameraPose | None = None,
    ) -> np.ndarray:
        """The frame seen from ``pose`` at ``t_s`` (HxWx3 uint8 BGR)."""
        img = self._draw_ground(pose, t_s)
        self._shadows(img, pose, bodies)
        self._draw_bodies(img, pose, bodies, self.light_gains(t_s))
        return self.post(img, pose, t_s, pose_exposure_start)
