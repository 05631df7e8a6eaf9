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

The bodies and their faces are :mod:`flight_sim.scene.bodies`, the ground texture
:mod:`flight_sim.scene.ground`; this module holds the :class:`Renderer` and its passes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import Executor
from typing import TypeVar

import cv2
import numpy as np

from companion.wire import CameraIntrinsics
from flight_sim.scene.bodies import Body, bodies_faces, body_faces
from flight_sim.scene.camera import CameraPose, ground_homography, project_points
from flight_sim.scene.ground import DETAIL_PERIOD_PX, GroundTexture, tileable_noise
from flight_sim.scene.scenarios import CameraSpec, LightingSpec

__all__ = ["CLOUD_RES_M", "PASSES", "SHADOW_FACTOR", "Lap", "Renderer"]

#: the passes of :meth:`Renderer.render`, in order (the names it reports to a ``lap`` callback)
PASSES = ("ground", "shadows", "bodies", "post")
#: a callback told the name of each pass as it ends
Lap = Callable[[str], None]


_T = TypeVar("_T")
#: a frame's body faces ready to fill: fixed-point vertices, each polygon's end, each polygon's colour
_Polygons = tuple[np.ndarray, list[int], list[tuple[int, int, int]]]


def _no_lap(name: str) -> None:
    pass


CLOUD_RES_M = 2.0  # metres per cloud-map texel
SHADOW_FACTOR = 0.55  # ground brightness in a body's sun shadow


def _cloud_map(rng: np.random.Generator, strength: float, period_px: int = 256) -> np.ndarray:
    """A tileable cloud-shadow map (255 = sunlit, 255 * (1 - strength) = full shadow), 3x3 periods stored."""
    (field_,) = tileable_noise(rng, period_px, (14.0,), pad=64)
    cover = np.clip((field_ - 0.3) * 1.5, 0.0, 1.0)  # about a third of the sky is cloud, soft edges
    tile = np.clip(255.0 * (1.0 - strength * cover), 0, 255).astype(np.uint8)
    return np.tile(tile, (3, 3))


_SHIFT = 4
_LIM = 2.0**26 / (1 << _SHIFT)  # keep fixed-point coordinates well inside int32


def _fixed(px: np.ndarray) -> np.ndarray:
    return np.round(np.minimum(np.maximum(px, -_LIM), _LIM) * (1 << _SHIFT)).astype(np.int32)


def _gain_lut(gains: tuple[float, float, float]) -> np.ndarray:
    """The per-channel table of ``cv2.multiply(img, (*gains, 0))`` for every uint8 value (1x256x3).

    Drawn with that very call, so ``cv2.LUT(img, _gain_lut(g))`` gives its pixels exactly, at a
    fraction of the cost (a scalar multiply converts every pixel to float and back).
    """
    return cv2.multiply(_RAMP3, (*gains, 0.0))


_RAMP3 = np.repeat(np.arange(256, dtype=np.uint8)[None, :, None], 3, axis=2)  # 1x256x3: every value
#: the sun shadows' darkening, ``cv2.multiply(roi, (SHADOW_FACTOR,) * 3)`` as a table
_SHADOW_LUT = _gain_lut((SHADOW_FACTOR, SHADOW_FACTOR, SHADOW_FACTOR))


class Renderer:
    """Renders frames of one world (ground texture, bodies, lighting) for a camera.

    ``camera`` gives the image formation (sensor noise, exposure and motion blur, JPEG round trip);
    ``intrinsics`` are the pinhole model of the same camera.
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        ground: GroundTexture,
        lighting: LightingSpec,
        sky_bgr: tuple[int, int, int],
        seed: int,
        camera: CameraSpec,
        n_noise: int = 8,
        half_res_ground: bool = False,
    ) -> None:
        self.intr = intrinsics
        #: draw a magnified ground's detail, clouds and colour modulation at half resolution and upsample
        #: once (about 1 ms less a frame; other pixels, so not the default: see :meth:`_draw_ground`)
        self.half_res_ground = half_res_ground
        self.ground = ground
        self.lighting = lighting
        self.sky_bgr = sky_bgr
        self.seed = seed
        self.camera = camera
        el, az = math.radians(lighting.sun_elevation_deg), math.radians(lighting.sun_azimuth_deg)
        self.to_sun = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)])
        rng = np.random.default_rng([seed, 0x401])
        self._light_phase = rng.uniform(0, 2 * math.pi, size=3)
        shape = (intrinsics.height_px, intrinsics.width_px, 3)
        self._noise: list[tuple[np.ndarray, np.ndarray]] = []
        if camera.noise_std > 0:
            for _ in range(n_noise):
                z = rng.normal(0.0, camera.noise_std, size=shape)
                self._noise.append(
                    (np.clip(z, 0, 255).astype(np.uint8), np.clip(-z, 0, 255).astype(np.uint8))
                )
        self._kernels: dict[tuple[int, int], np.ndarray] = {}
        # ground -> texel of every mip level, inverted once (the homography of a frame composes with it)
        self._ground_from_tex = tuple(
            np.linalg.inv(ground.tex_from_ground(k)) for k in range(len(ground.levels))
        )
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
    def _cloud_shadows(
        self, h_img: np.ndarray, t_s: float, centre_ne_m: tuple[float, float], out_div: int = 1
    ) -> np.ndarray:
        """Cloud shadows drifting with the wind as a single-channel map (255 = sunlit) of the image's
        size divided by ``out_div``.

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
        out = (intr.width_px // out_div, intr.height_px // out_div)
        return cv2.resize(small, out, interpolation=cv2.INTER_LINEAR)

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
        h_tex = h_img @ self._ground_from_tex[level]
        gains = self.light_gains(t_s)
        lut = _gain_lut(gains)
        # BORDER_CONSTANT is OpenCV's fast path (reflect/wrap borders cost 2-5x per frame)
        border = dict(borderMode=cv2.BORDER_CONSTANT, borderValue=g.border_bgr)
        magnified = fp * 2.0 <= g.res_m * (2**level)
        # half_res_ground: a magnified ground's modulation is drawn at the half resolution of its warp
        div = 2 if magnified and self.half_res_ground else 1
        if magnified:
            # the texture is magnified at least 2x: warp at half resolution and upsample (4x fewer samples)
            half = (intr.width_px // 2, intr.height_px // 2)
            sc = np.diag([half[0] / intr.width_px, half[1] / intr.height_px, 1.0])
            small = cv2.warpPerspective(g.levels[level], sc @ h_tex, half, flags=cv2.INTER_LINEAR, **border)
            # the scene's light gains on a quarter of the pixels
            img = cv2.LUT(small, lut)
            if div == 1:
                img = cv2.resize(img, size, interpolation=cv2.INTER_LINEAR)
        else:
            img = cv2.LUT(
                cv2.warpPerspective(g.levels[level], h_tex, size, flags=cv2.INTER_LINEAR, **border), lut
            )
        out = (intr.width_px // div, intr.height_px // div)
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
            if div != 1:
                h_det = np.diag([out[0] / intr.width_px, out[1] / intr.height_px, 1.0]) @ h_det
            det = cv2.warpPerspective(
                g.detail,
                h_det,
                out,
                flags=cv2.INTER_NEAREST,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=128,
            )
        else:
            det = None
        # one colour multiply for detail and cloud shadows together (single-channel products first, 128 = neutral)
        clouds = self._cloud_shadows(h_img, t_s, (n0, e0), div) if self._clouds is not None else None
        if det is not None and clouds is not None:
            mod = cv2.multiply(det, clouds, scale=1.0 / 255.0)
        elif clouds is not None:
            mod = cv2.multiply(clouds, 128.0 / 255.0)
        else:
            mod = det
        if mod is not None:
            img = cv2.multiply(img, cv2.cvtColor(mod, cv2.COLOR_GRAY2BGR), scale=1.0 / 128.0)
        if div != 1:
            img = cv2.resize(img, size, interpolation=cv2.INTER_LINEAR)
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

    def _shadow_hulls(self, pose: CameraPose, bodies: list[Body]) -> list[np.ndarray]:
        """The image polygons of the bodies' sun shadows (no pixels touched)."""
        return [hh for hh in (self._shadow_hull(pose, b) for b in bodies) if hh is not None]

    @staticmethod
    def _darken(img: np.ndarray, hulls: list[np.ndarray]) -> None:
        """Darken the ground under every shadow polygon (one mask over their joint bounding box)."""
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
        dark = cv2.LUT(roi, _SHADOW_LUT)
        cv2.copyTo(dark, mask, roi)

    def _shadows(self, img: np.ndarray, pose: CameraPose, bodies: list[Body]) -> None:
        """Darken the ground under every body's shadow."""
        self._darken(img, self._shadow_hulls(pose, bodies))

    def body_faces(
        self, pose: CameraPose, body: Body, gains: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ) -> list[tuple[float, np.ndarray, tuple[int, int, int]]]:
        return body_faces(pose, self.intr, body, self.to_sun, self.lighting.ambient, gains)

    def _body_polygons(
        self, pose: CameraPose, bodies: list[Body], gains: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ) -> _Polygons | None:
        """The bodies' visible faces in painter's order (bodies far to near, each body's faces far to
        near) as fixed-point polygons and colours; None when nothing is to be drawn (no pixels touched)."""
        cam_pos = pose.position_ned_m
        faces = bodies_faces(pose, self.intr, bodies, self.to_sun, self.lighting.ambient, gains)
        if not bodies:
            return None
        dist = [float(np.linalg.norm(b.center_ned_m - cam_pos)) for b in bodies]
        order = sorted(range(len(bodies)), key=lambda i: -dist[i])
        drawn = [f for i in order for f in sorted(faces[i], key=lambda f: -f[0])]
        if not drawn:
            return None
        # every polygon to fixed point in one pass, then split back (the same values as one at a time)
        fixed = _fixed(np.concatenate([poly for _, poly, _ in drawn]))
        ends = np.cumsum([len(poly) for _, poly, _ in drawn]).tolist()
        return fixed, ends, [col for _, _, col in drawn]

    @staticmethod
    def _fill(img: np.ndarray, polygons: _Polygons | None) -> None:
        if polygons is None:
            return
        fixed, ends, colours = polygons
        start = 0
        for col, end in zip(colours, ends):
            cv2.fillConvexPoly(img, fixed[start:end], col, cv2.LINE_AA, _SHIFT)
            start = end

    def _draw_bodies(
        self,
        img: np.ndarray,
        pose: CameraPose,
        bodies: list[Body],
        gains: tuple[float, float, float] = (1.0, 1.0, 1.0),
    ) -> None:
        """Painter's algorithm: bodies far to near, each body's faces far to near."""
        self._fill(img, self._body_polygons(pose, bodies, gains))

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
        cam = self.camera
        if cam.motion_blur and pose_exposure_start is not None and cam.exposure_s > 0:
            img = self._blur(img, pose, pose_exposure_start)
        if self._noise:
            rng = np.random.default_rng([self.seed, round(t_s * 1e9) & 0xFFFFFFFFFFFF])
            a, b = rng.integers(len(self._noise), size=2)
            img = cv2.subtract(cv2.add(img, self._noise[a][0]), self._noise[b][1])
        if cam.jpeg_quality > 0:
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(cam.jpeg_quality)])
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
        lap: Lap | None = None,
    ) -> np.ndarray:
        """The frame seen from ``pose`` at ``t_s`` (HxWx3 uint8 BGR).

        ``lap`` (optional) is called with each pass's name (:data:`PASSES`) as the pass ends: a
        benchmark times the passes of the very call that renders the frame.
        """
        lap = lap or _no_lap
        img = self._draw_ground(pose, t_s)
        lap("ground")
        self._shadows(img, pose, bodies)
        lap("shadows")
        self._draw_bodies(img, pose, bodies, self.light_gains(t_s))
        lap("bodies")
        img = self.post(img, pose, t_s, pose_exposure_start)
        lap("post")
        return img

    def render_overlapped(
        self,
        pool: Executor,
        pose: CameraPose,
        t_s: float,
        bodies: list[Body],
        pose_exposure_start: CameraPose | None = None,
        meanwhile: Callable[[], _T] | None = None,
    ) -> tuple[np.ndarray, _T | None]:
        """:meth:`render`'s frame, with the ground pass (mostly OpenCV, which lets go of the GIL) on
        ``pool``'s thread while this thread places the shadows and the bodies' faces and runs
        ``meanwhile`` (the world's ground truth); the same calls on the same inputs, so the same
        pixels. Returns the frame and what ``meanwhile`` returned."""
        ground = pool.submit(self._draw_ground, pose, t_s)
        try:
            hulls = self._shadow_hulls(pose, bodies)
            polygons = self._body_polygons(pose, bodies, self.light_gains(t_s))
            extra = meanwhile() if meanwhile is not None else None
        finally:
            img = ground.result()  # also when this thread failed: nothing is left drawing
        self._darken(img, hulls)
        self._fill(img, polygons)
        return self.post(img, pose, t_s, pose_exposure_start), extra
