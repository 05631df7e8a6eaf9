"""The simulated world: targets moving on scripted paths, static occluders, the ground, and the camera.

``World(scenario, seed)`` is deterministic: target states are pure functions of (scenario, t), and a
rendered frame is a pure function of (scenario, seed, t, camera pose). ``step_to`` only records the
current time (for callers that like a stepping interface); nothing accumulates.

Ground truth (:meth:`World.ground_truth`): the box of the target's projected 3D extent (the 8 corners
of its oriented bounding box, with edges clipped at the near plane), clipped to the image, and how
much of the target's silhouette is visible (inside the image and not hidden by nearer occluders or
distractors): ``IN_VIEW`` (>= 98 % visible), ``PARTIAL``, ``OUT_OF_VIEW`` (nothing visible; box NaN).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from concurrent.futures import Executor

import cv2
import numpy as np

from companion.wire import CameraIntrinsics, GroundTruth, Visibility
from flight_sim.scene.bodies import BOX_EDGES, Body, bodies_faces, box_corners, boxes_corners, occluder_body
from flight_sim.scene.camera import NEAR_PLANE_M, CameraPose, camera_to_pixels, world_to_camera
from flight_sim.scene.ground import GroundTexture, build_ground_texture
from flight_sim.scene.render import Lap, Renderer
from flight_sim.scene.scenarios import Scenario
from flight_sim.scene.targets import TargetSpec, TargetState, Trajectory, body_parts
from pvtpp.fieldchecks import finite

__all__ = ["IN_VIEW_FRACTION", "World"]

#: a target at least this visible counts as IN_VIEW; less (but some) is PARTIAL
IN_VIEW_FRACTION = 0.98
_MASK_PX = 256  # visibility masks are rasterised at most this large


@functools.lru_cache(maxsize=8)
def _trajectory(path) -> Trajectory:  # TargetPath is frozen and hashable
    return Trajectory(path)


@functools.lru_cache(maxsize=2)
def _ground(scenario: Scenario, seed: int) -> GroundTexture:
    roads, foot = [], []
    for spec in (scenario.target, *scenario.distractors):
        pl = _trajectory(spec.path).polyline_ne_m()
        # roads run on beyond both ends of a path
        for end, nxt in ((0, 1), (-1, -2)):
            d = pl[end] - pl[nxt]
            d = d / max(float(np.hypot(*d)), 1e-9)
            ext = pl[end] + d * scenario.ground.margin_m
            pl = np.vstack([ext[None], pl]) if end == 0 else np.vstack([pl, ext[None]])
        (roads if spec.kind == "car" else foot).append(pl)
    clear = [np.array([[o.north_m, o.east_m]]) for o in scenario.occluders]
    return build_ground_texture(scenario.ground, roads, foot, clear, seed)


def _extent_corners(spec: TargetSpec, state: TargetState) -> np.ndarray:
    L, W, H = spec.length_m, spec.width_m, spec.height_m
    return box_corners(
        (state.north_m, state.east_m),
        state.down_m,
        state.heading_deg,
        (-L / 2, L / 2, -W / 2, W / 2, -H, 0.0),
    )


def _target_body(spec: TargetSpec, state: TargetState, distance_m: float = 0.0) -> Body:
    parts = body_parts(spec, distance_m)
    corners = boxes_corners(
        (state.north_m, state.east_m), state.down_m, state.heading_deg, np.array([p[0] for p in parts])
    )
    return Body(corners, tuple(p[1] for p in parts))


class World:
    """Targets, occluders, ground and a pinhole camera for one scenario and seed."""

    def __init__(self, scenario: Scenario, seed: int | None = None, half_res_ground: bool = False) -> None:
        """``half_res_ground``: the renderer's faster ground with other pixels (see
        :class:`~flight_sim.scene.render.Renderer`); off, every frame is the reference one."""
        self.scenario = scenario
        self.half_res_ground = half_res_ground
        self.seed = int(scenario.seed if seed is None else seed)
        cam = scenario.camera
        self.intrinsics = CameraIntrinsics.from_hfov(cam.width_px, cam.height_px, cam.hfov_deg)
        self.fps = cam.fps
        self.target = _trajectory(scenario.target.path)
        self.distractors = [_trajectory(d.path) for d in scenario.distractors]
        self._occluder_bodies = [occluder_body(o, self.seed) for o in scenario.occluders]
        self._renderer: Renderer | None = None
        self.t_s = 0.0

    # -- time and states ------------------------------------------------------------------------------
    def step_to(self, t_s: float) -> TargetState:
        """Advance (or rewind) the world to ``t_s``; returns the target's state there."""
        self.t_s = finite("World.step_to: t_s", t_s)
        return self.target.state(self.t_s)

    def target_state(self, t_s: float | None = None) -> TargetState:
        return self.target.state(self.t_s if t_s is None else t_s)

    def distractor_states(self, t_s: float | None = None) -> list[TargetState]:
        t = self.t_s if t_s is None else t_s
        return [d.state(t) for d in self.distractors]

    def frame_time_s(self, frame_index: int) -> float:
        return frame_index / self.fps

    # -- bodies ---------------------------------------------------------------------------------------
    def bodies(self, t_s: float) -> tuple[Body, list[Body]]:
        """The target's body and every other body (distractors, occluders) at ``t_s``."""
        target = _target_body(self.scenario.target, self.target.state(t_s), self.target.distance_m(t_s))
        others = [
            _target_body(s, d.state(t_s), d.distance_m(t_s))
            for s, d in zip(self.scenario.distractors, self.distractors)
        ]
        return target, others + self._occluder_bodies

    @property
    def renderer(self) -> Renderer:
        if self._renderer is None:
            sc = self.scenario
            self._renderer = Renderer(
                self.intrinsics,
                _ground(sc, self.seed),
                sc.lighting,
                sc.ground.sky_bgr,
                self.seed,
                sc.camera,
                half_res_ground=self.half_res_ground,
            )
        return self._renderer

    # -- ground truth ---------------------------------------------------------------------------------
    def projected_extent(self, cam: CameraPose, t_s: float) -> np.ndarray | None:
        """Pixels (Nx2) of the target's 3D extent, with edges crossing the near plane clipped; None if behind."""
        corners = _extent_corners(self.scenario.target, self.target.state(t_s))
        c = world_to_camera(cam, corners)
        z = c[:, 2]
        pts = [c[z >= NEAR_PLANE_M]]
        for a, b in BOX_EDGES:
            if (z[a] >= NEAR_PLANE_M) != (z[b] >= NEAR_PLANE_M):
                t = (NEAR_PLANE_M - z[a]) / (z[b] - z[a])
                pts.append((c[a] + t * (c[b] - c[a]))[None])
        p = np.vstack(pts)
        if len(p) == 0:
            return None
        return camera_to_pixels(p, self.intrinsics)

    def ground_truth(
        self,
        cam: CameraPose,
        t_s: float,
        frame_index: int | None = None,
        _bodies: tuple[Body, list[Body]] | None = None,
    ) -> GroundTruth:
        """The target's ground truth for a frame exposed at ``t_s`` from ``cam`` (no rendering)."""
        intr = self.intrinsics
        fi = round(t_s * self.fps) if frame_index is None else int(frame_index)
        state = self.target.state(t_s)
        nan = math.nan

        def out_of_view() -> GroundTruth:
            return GroundTruth(
                fi, round(t_s * 1e9), nan, nan, nan, nan, Visibility.OUT_OF_VIEW, 0.0,
                state.north_m, state.east_m, state.down_m, state.speed_m_s,
            )  # fmt: skip

        uv = self.projected_extent(cam, t_s)
        if uv is None or len(uv) < 3:
            return out_of_view()
        w, h = intr.width_px, intr.height_px
        x0, y0 = uv.min(axis=0)
        x1, y1 = uv.max(axis=0)
        cx0, cy0, cx1, cy1 = max(x0, 0.0), max(y0, 0.0), min(x1, float(w)), min(y1, float(h))
        if cx1 <= cx0 or cy1 <= cy0:
            return out_of_view()
        _, frac = self._fractions(cam, t_s, uv, _bodies)
        if frac <= 0.0:
            return out_of_view()
        vis = Visibility.IN_VIEW if frac >= IN_VIEW_FRACTION else Visibility.PARTIAL
        return GroundTruth(
            fi, round(t_s * 1e9), float(cx0), float(cy0), float(cx1 - cx0), float(cy1 - cy0), vis, frac,
            state.north_m, state.east_m, state.down_m, state.speed_m_s,
        )  # fmt: skip

    def visibility_detail(self, cam: CameraPose, t_s: float) -> tuple[np.ndarray | None, float, float]:
        """(unclipped extent box ``[x, y, w, h]`` or None, share inside the image, share visible).

        "Visible" is inside the image and not covered by nearer bodies; the difference between the two
        shares is what occluders hide (dataset attributes tell occlusion from leaving the frame by it).
        """
        uv = self.projected_extent(cam, t_s)
        if uv is None or len(uv) < 3:
            return None, 0.0, 0.0
        x0, y0 = uv.min(axis=0)
        x1, y1 = uv.max(axis=0)
        inside, visible = self._fractions(cam, t_s, uv)
        return np.array([x0, y0, x1 - x0, y1 - y0]), inside, visible

    def _fractions(
        self, cam: CameraPose, t_s: float, uv: np.ndarray, bodies: tuple[Body, list[Body]] | None = None
    ) -> tuple[float, float]:
        """Shares of the target's silhouette inside the image, and inside and not covered by nearer bodies."""
        hull = cv2.convexHull(uv.astype(np.float32)).reshape(-1, 2).astype(np.float64)
        x0, y0 = hull.min(axis=0)
        x1, y1 = hull.max(axis=0)
        scale = min(1.0, _MASK_PX / max(x1 - x0, y1 - y0, 1e-6))
        size = (math.ceil((x1 - x0) * scale) + 2, math.ceil((y1 - y0) * scale) + 2)

        def to_mask(p: np.ndarray) -> np.ndarray:
            return np.round(((p - (x0, y0)) * scale + 1.0) * 16).astype(np.int32)

        sil = np.zeros((size[1], size[0]), np.uint8)
        cv2.fillConvexPoly(sil, to_mask(hull), 1, cv2.LINE_8, 4)
        total = int(sil.sum())
        if total == 0:
            return 0.0, 0.0
        # the image rectangle
        w, h = self.intrinsics.width_px, self.intrinsics.height_px
        inside = np.zeros_like(sil)
        r = to_mask(np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]))
        cv2.fillConvexPoly(inside, r, 1, cv2.LINE_8, 4)
        vis = sil & inside
        n_inside = int(vis.sum())
        if n_inside == 0:
            return 0.0, 0.0
        # nearer bodies
        target, others = self.bodies(t_s) if bodies is None else bodies
        cam_pos = cam.position_ned_m
        d_t = float(np.linalg.norm(target.center_ned_m - cam_pos))
        nearer = [b for b in others if float(np.linalg.norm(b.center_ned_m - cam_pos)) < d_t]
        for faces in bodies_faces(cam, self.intrinsics, nearer):
            for _, poly, _ in faces:
                if (
                    poly[:, 0].max() < x0
                    or poly[:, 0].min() > x1
                    or poly[:, 1].max() < y0
                    or poly[:, 1].min() > y1
                ):
                    continue
                cv2.fillConvexPoly(vis, np.clip(to_mask(poly), -(2**26), 2**26), 0, cv2.LINE_8, 4)
        return float(min(1.0, n_inside / total)), float(min(1.0, vis.sum() / total))

    # -- rendering ------------------------------------------------------------------------------------
    def render(
        self,
        cam: CameraPose,
        t_s: float,
        frame_index: int | None = None,
        cam_exposure_start: CameraPose | None = None,
        lap: Lap | None = None,
        pool: Executor | None = None,
    ) -> tuple[np.ndarray, GroundTruth]:
        """The frame exposed at ``t_s`` from ``cam`` (HxWx3 uint8 BGR) and its ground truth.

        ``cam_exposure_start`` is the pose at ``t_s - camera.exposure_s``; with it, the camera's motion
        during the exposure blurs the image (when the scenario's camera has ``motion_blur``). ``lap``
        (optional) is told the end of each stage: ``"scene"`` (the bodies placed), the renderer's
        passes (:data:`flight_sim.scene.render.PASSES`), then ``"gt"``. ``pool`` (a one-thread
        executor): the ground pass runs on its thread while this one computes the rest and the
        ground truth (:meth:`Renderer.render_overlapped`: the same bytes, sooner on a second
        core; no ``lap`` then).
        """
        target, others = self.bodies(t_s)
        if pool is not None:  # the ground pass on pool's thread, the ground truth meanwhile here
            return self.renderer.render_overlapped(
                pool,
                cam,
                t_s,
                [target, *others],
                cam_exposure_start,
                lambda: self.ground_truth(cam, t_s, frame_index, (target, others)),
            )
        if lap is not None:
            lap("scene")
        img = self.renderer.render(cam, t_s, [target, *others], cam_exposure_start, lap)
        gt = self.ground_truth(cam, t_s, frame_index, (target, others))
        if lap is not None:
            lap("gt")
        return img, gt

    def capture(
        self,
        t_ns: int,
        frame_index: int,
        cam: CameraPose,
        cam_exposure_start: CameraPose | None = None,
        lap: Lap | None = None,
        pool: Executor | None = None,
    ) -> tuple[np.ndarray, GroundTruth]:
        """What the simulator publishes for camera frame ``frame_index`` exposed at ``t_ns`` (integer
        simulated ns): the world stepped there, the frame rendered from ``cam`` and its ground truth
        stamped with exactly ``(frame_index, t_ns)``. ``flight-sim serve`` and the render benchmark
        both capture their frames through here.
        """
        t_s = t_ns / 1e9
        self.step_to(t_s)
        image, gt = self.render(cam, t_s, frame_index, cam_exposure_start, lap, pool)
        return image, dataclasses.replace(gt, frame_index=frame_index, t_capture_ns=t_ns)
