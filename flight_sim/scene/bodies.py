"""Drawable bodies: boxes placed on the ground, and their visible, shaded faces as image polygons.

A :class:`Body` is a set of boxes (8 NED corners each, indexed by bits: x 1, y 2, z 4) with one colour
per box. :func:`bodies_faces` projects every box of every body in one vectorised pass: faces are
back-face culled, clipped against the near plane, culled when entirely off the image and shaded
(Lambert from the sun plus ambient, times the scene's light gains). The renderer paints them far to
near; the world's visibility masks use the same faces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from companion.wire import CameraIntrinsics
from flight_sim.scene.camera import NEAR_PLANE_M, CameraPose, camera_to_pixels
from flight_sim.scene.scenarios import OccluderSpec

__all__ = [
    "BOX_EDGES",
    "Body",
    "bodies_faces",
    "body_faces",
    "box_corners",
    "boxes_corners",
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
    # (B, 6, 4, 2), valid where the whole face is in front (the others get z = 1, not to divide by 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        zs = np.where(zin, fcam[..., 2], 1.0)
        px = camera_to_pixels(np.concatenate([fcam[..., :2], zs[..., None]], axis=-1), intr)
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
    bs, fs = np.nonzero(use)
    # Python numbers for the per-face loop (numpy scalars are slow to index and convert one by one)
    sel_dist = dist[bs, fs].tolist()
    sel_cols = [tuple(c) for c in cols[bs, fs].tolist()]
    sel_allin = allin[bs, fs].tolist()
    sel_owner = owner[bs].tolist()
    sel_px = px[bs, fs]
    for k in range(len(sel_dist)):
        if sel_allin[k]:
            poly_px = sel_px[k]
        else:
            poly = _clip_near(fcam[bs[k], fs[k]])
            if len(poly) < 3:
                continue
            poly_px = camera_to_pixels(poly, intr)
        out[sel_owner[k]].append((sel_dist[k], poly_px, sel_cols[k]))
    return out
