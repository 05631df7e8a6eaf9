"""Export rendered sequences in the DTB70 or the UAV123 folder layout (for training and e-LAE).

The DTB70 layout (``layout="dtb70"``, the default; read by :func:`pvtpp.data.dtb.load_dtb70`)::

    DIR/dataset.json                 what was rendered: scenario, seeds, camera intrinsics, fps, chase set-ups
    DIR/attributes.csv               one row per sequence: name, frames, then the attribute flags (0/1)
    DIR/<seq>/img/00001.jpg ...      the frames, 1-based file names (DTB70 style)
    DIR/<seq>/groundtruth_rect.txt   one line per frame: x,y,w,h (0-based pixels, top-left corner and size,
                                     clipped to the image); NaN,NaN,NaN,NaN when the target is out of view
                                     or fully occluded (UAV123 convention)
    DIR/<seq>/attributes.txt         the sequence's flags as one comma-separated 0/1 line, in ATTRIBUTES order
    DIR/<seq>/frames.csv             per frame: frame,t_s,visibility (0 in view, 1 partial, 2 out of view),
                                     visible_fraction,inside_fraction,cx_px,cy_px,motion_px
    DIR/<seq>/camera.csv             per frame: the camera pose (north_m,east_m,down_m,roll_deg,pitch_deg,yaw_deg)
    DIR/<seq>/lookalikes.csv         per frame and look-alike in the image: frame,index,x,y,w,h (the
                                     distractor's extent clipped to the image; hard negatives for training)

The UAV123 layout (``layout="uav123"``, the e-LAE toolkit's flat copy; read by
:func:`pvtpp.data.uav.load_uav123`) holds the same files elsewhere::

    DIR/dataset.json, DIR/attributes.csv         as above
    DIR/anno/<seq>.txt                           the ground truth (as groundtruth_rect.txt above)
    DIR/anno/att/<seq>.txt                       the 12 UAV123 flags in its order (UAV123_ATTRIBUTES); BC
                                                 (background clutter) and VC (viewpoint change) are not
                                                 computed here and written 0
    DIR/data_seq/<seq>/000001.jpg ...            the frames, 1-based 6-digit names (UAV123 style)
    DIR/meta/<seq>/attributes.txt, frames.csv, camera.csv   as above

Sequence ``i`` of ``N`` is named ``<scenario>_<i:03d>`` and differs from the others by its world seed
(ground texture, noise, lighting), its chase camera (distance, altitude, side offset, lag, pointing
jitter), its start time within the scenario and, for random-manoeuvre paths, the path seed; all drawn
from the export seed, so an export is reproducible.

With ``routes="random-turns"`` every sequence instead gets a random manoeuvre of its own: target
(``targets``: car, person), route, look-alikes, trees and a chase camera in the missions' geometry
(:mod:`flight_sim.scene.dataset_routes`), starting at the route's start; ``dataset.json`` records each
sequence's target kind and route type.

Attributes (after UAV123's definitions, computed from the ground truth):

- ``SV`` scale variation: the extent's size (sqrt of area) leaves [0.5, 2] x the first frame's
- ``ARC`` aspect ratio change: the extent's aspect ratio leaves [0.5, 2] x the first frame's
- ``LR`` low resolution: some frame's visible box has fewer than 400 pixels
- ``FM`` fast motion: the box centre moves more than 20 px between consecutive frames
- ``POC`` partial occlusion: some frame has between 2 % and 98 % of the in-image target hidden
- ``FOC`` full occlusion: some frame has the target inside the image but entirely hidden
- ``OV`` out of view: some part of the target leaves the image
- ``IV`` illumination variation: the scene brightness changes by more than 15 % over the sequence
- ``SOB`` similar object: look-alike distractors are in the scenario
- ``CM`` camera motion: always 1 (the camera flies)
"""

from __future__ import annotations

import csv
import json
import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from companion.wire import Visibility
from flight_sim.scene.chase import ChaseCamera, ChaseSpec
from flight_sim.scene.dataset_routes import ROUTE_MODES, manoeuvre_sequence
from flight_sim.scene.scenarios import Scenario
from flight_sim.scene.world import IN_VIEW_FRACTION, World
from pvtpp.config import to_dict
from pvtpp.data.uav import UAV123_ATTRIBUTES
from pvtpp.fieldchecks import at_least

__all__ = [
    "ATTRIBUTES",
    "LAYOUTS",
    "ROUTE_MODES",
    "SequenceInfo",
    "SequencePaths",
    "export_dataset",
    "render_sequence",
    "sequence_attributes",
]

log = logging.getLogger(__name__)

ATTRIBUTES = ("SV", "ARC", "LR", "FM", "POC", "FOC", "OV", "IV", "SOB", "CM")
#: the folder layouts :func:`export_dataset` writes (the first is the default)
LAYOUTS = ("dtb70", "uav123")


@dataclass(frozen=True)
class SequencePaths:
    """Where one sequence's files go: frames, ground truth, the extra per-frame files
    (``attributes.txt``, ``frames.csv``, ``camera.csv``) and, for UAV123, its 12-flag attribute file."""

    img_dir: Path
    image_digits: int
    gt_file: Path
    extras_dir: Path
    uav123_att_file: Path | None = None

    @classmethod
    def dtb70(cls, seq_dir: Path) -> SequencePaths:
        return cls(seq_dir / "img", 5, seq_dir / "groundtruth_rect.txt", seq_dir)

    @classmethod
    def uav123(cls, root: Path, name: str) -> SequencePaths:
        anno = root / "anno"
        return cls(
            root / "data_seq" / name,
            6,
            anno / f"{name}.txt",
            root / "meta" / name,
            anno / "att" / f"{name}.txt",
        )

    @classmethod
    def for_layout(cls, layout: str, root: Path, name: str) -> SequencePaths:
        if layout == "dtb70":
            return cls.dtb70(root / name)
        if layout == "uav123":
            return cls.uav123(root, name)
        raise ValueError(f"unknown dataset layout {layout!r} (known: {', '.join(LAYOUTS)})")


@dataclass(frozen=True)
class SequenceInfo:
    name: str
    n_frames: int
    world_seed: int
    start_s: float
    chase: ChaseSpec
    attributes: dict[str, int]
    target_kind: str = "car"
    route_type: str = ""


def sequence_attributes(
    extents: np.ndarray,
    boxes: np.ndarray,
    inside: np.ndarray,
    visible: np.ndarray,
    gains: np.ndarray,
    sob: bool,
) -> dict[str, int]:
    """UAV123-style flags from per-frame unclipped extents, GT boxes, inside/visible shares and light gains."""
    ok = ~np.isnan(extents[:, 2])
    flags = dict.fromkeys(ATTRIBUTES, 0)
    if ok.any():
        size = np.sqrt(np.maximum(extents[ok, 2] * extents[ok, 3], 1e-9))
        ratio = size / size[0]
        flags["SV"] = int(np.any((ratio < 0.5) | (ratio > 2.0)))
        ar = extents[ok, 2] / np.maximum(extents[ok, 3], 1e-9)
        ar_ratio = ar / ar[0]
        flags["ARC"] = int(np.any((ar_ratio < 0.5) | (ar_ratio > 2.0)))
    seen = ~np.isnan(boxes[:, 0])
    if seen.any():
        flags["LR"] = int(np.any(boxes[seen, 2] * boxes[seen, 3] < 400.0))
        centres = boxes[:, :2] + boxes[:, 2:] / 2
        step = np.hypot(*np.diff(centres, axis=0).T)
        flags["FM"] = int(np.nanmax(step, initial=0.0) > 20.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        hidden = np.where(inside > 0, 1.0 - visible / inside, 0.0)
    flags["POC"] = int(np.any((hidden > 1.0 - IN_VIEW_FRACTION) & (hidden < 1.0 - 1e-6) & (inside > 0)))
    flags["FOC"] = int(np.any((inside > 0.5) & (visible <= 0.0)))
    flags["OV"] = int(np.any(inside < IN_VIEW_FRACTION))
    flags["IV"] = int(gains.max() / max(gains.min(), 1e-9) > 1.15)
    flags["SOB"] = int(sob)
    flags["CM"] = 1
    return flags


def render_sequence(
    world: World,
    chase: ChaseCamera,
    out_dir: Path | SequencePaths,
    n_frames: int,
    start_s: float,
    jpeg_quality: int,
    progress=None,
) -> dict[str, int]:
    """Render ``n_frames`` frames from ``start_s`` into ``out_dir`` (a DTB70 sequence folder, or the
    :class:`SequencePaths` of a layout); returns the flags."""
    import cv2

    paths = out_dir if isinstance(out_dir, SequencePaths) else SequencePaths.dtb70(Path(out_dir))
    img_dir = paths.img_dir
    img_dir.mkdir(parents=True, exist_ok=True)
    paths.extras_dir.mkdir(parents=True, exist_ok=True)
    paths.gt_file.parent.mkdir(parents=True, exist_ok=True)
    fps = world.fps
    exposure = world.scenario.camera.exposure_s
    boxes = np.full((n_frames, 4), np.nan)
    extents = np.full((n_frames, 4), np.nan)
    inside = np.zeros(n_frames)
    visible = np.zeros(n_frames)
    gains = np.zeros(n_frames)
    rows, poses, alikes = [], [], []
    shadows = _look_alike_worlds(world)
    for i in range(n_frames):
        t = start_s + i / fps
        pose = chase.pose(t)
        img, gt = world.render(pose, t, i, chase.pose(t - exposure))
        alikes.extend((i + 1, k, *b) for k, b in _look_alike_boxes(shadows, pose, t))
        img_file = img_dir / f"{i + 1:0{paths.image_digits}d}.jpg"
        if not cv2.imwrite(str(img_file), img, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality]):
            raise OSError(f"cannot write {img_file}")
        ext, inside[i], visible[i] = world.visibility_detail(pose, t)
        if ext is not None:
            extents[i] = ext
        if gt.visibility != Visibility.OUT_OF_VIEW:
            boxes[i] = (gt.x_px, gt.y_px, gt.w_px, gt.h_px)
        gains[i] = world.renderer.light_gains(t)[1]
        rows.append((i, t, int(gt.visibility), gt.visible_fraction, inside[i]))
        poses.append((i, pose.north_m, pose.east_m, pose.down_m, pose.roll_deg, pose.pitch_deg, pose.yaw_deg))
        if progress is not None:
            progress.update(1)
    with open(paths.gt_file, "w") as f:
        for b in boxes:
            f.write("NaN,NaN,NaN,NaN\n" if np.isnan(b[0]) else ",".join(f"{v:.2f}" for v in b) + "\n")
    centres = boxes[:, :2] + boxes[:, 2:] / 2
    motion = np.concatenate([[np.nan], np.hypot(*np.diff(centres, axis=0).T)])
    with open(paths.extras_dir / "frames.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "frame",
                "t_s",
                "visibility",
                "visible_fraction",
                "inside_fraction",
                "cx_px",
                "cy_px",
                "motion_px",
            ]
        )
        for (i, t, vis, vf, inf), c, m in zip(rows, centres, motion):
            w.writerow(
                [i + 1, f"{t:.6f}", vis, f"{vf:.4f}", f"{inf:.4f}", f"{c[0]:.2f}", f"{c[1]:.2f}", f"{m:.2f}"]
            )
    with open(paths.extras_dir / "camera.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "north_m", "east_m", "down_m", "roll_deg", "pitch_deg", "yaw_deg"])
        for p in poses:
            w.writerow([p[0] + 1, *(f"{v:.4f}" for v in p[1:])])
    with open(paths.extras_dir / "lookalikes.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "index", "x", "y", "w", "h"])
        for row in alikes:
            w.writerow([*row[:2], *(f"{v:.2f}" for v in row[2:])])
    flags = sequence_attributes(extents, boxes, inside, visible, gains, bool(world.scenario.distractors))
    (paths.extras_dir / "attributes.txt").write_text(",".join(str(flags[a]) for a in ATTRIBUTES) + "\n")
    if paths.uav123_att_file is not None:
        paths.uav123_att_file.parent.mkdir(parents=True, exist_ok=True)
        paths.uav123_att_file.write_text(",".join(str(flags.get(a, 0)) for a in UAV123_ATTRIBUTES) + "\n")
    return flags


def _look_alike_worlds(world: World) -> list[World]:
    """One world per distractor with that distractor as its target (for its projected extent only)."""
    sc = world.scenario
    return [World(replace(sc, target=d, distractors=(), occluders=()), world.seed) for d in sc.distractors]


def _look_alike_boxes(shadows: list[World], pose, t_s: float) -> list[tuple[int, np.ndarray]]:
    """(index, clipped x, y, w, h) of every look-alike at least 4 x 4 px inside the image."""
    out = []
    for k, shadow in enumerate(shadows):
        uv = shadow.projected_extent(pose, t_s)
        if uv is None or len(uv) < 3:
            continue
        w, h = shadow.intrinsics.width_px, shadow.intrinsics.height_px
        x0, y0 = np.maximum(uv.min(axis=0), 0.0)
        x1, y1 = np.minimum(uv.max(axis=0), (float(w), float(h)))
        if x1 - x0 >= 4.0 and y1 - y0 >= 4.0:
            out.append((k, np.array([x0, y0, x1 - x0, y1 - y0])))
    return out


def _sequence_setup(
    scenario: Scenario,
    seed: int,
    i: int,
    n_frames: int,
    routes: str = ROUTE_MODES[0],
    targets: tuple[str, ...] = ("car",),
) -> tuple[Scenario, int, float, ChaseSpec]:
    rng = np.random.default_rng([seed, i, 0xDA7A])
    world_seed = int(rng.integers(0, 2**31 - 1))
    if routes == "random-turns":
        sc, chase = manoeuvre_sequence(scenario, targets, rng, i, n_frames, world_seed)
        return sc, world_seed, 0.0, chase
    sc = scenario
    if sc.target.path.type == "random":
        sc = replace(
            sc, target=replace(sc.target, path=replace(sc.target.path, seed=int(rng.integers(0, 2**31 - 1))))
        )
    seq_s = n_frames / sc.camera.fps
    start = float(rng.uniform(0.0, max(0.0, sc.duration_s - seq_s))) if i > 0 else 0.0
    chase = ChaseSpec(
        behind_m=float(rng.uniform(12.0, 30.0)),
        altitude_m=float(rng.uniform(15.0, 40.0)),
        lateral_m=float(rng.uniform(-8.0, 8.0)),
        lag_s=float(rng.uniform(0.2, 1.0)),
        jitter_deg=float(rng.uniform(0.5, 3.0)),
        jitter_period_s=float(rng.uniform(3.0, 10.0)),
        seed=world_seed,
    )
    if i == 0:  # the first sequence is the scenario as specified
        chase = ChaseSpec(seed=world_seed)
    return sc, world_seed, round(start, 3), chase


def export_dataset(
    scenario: Scenario,
    n_sequences: int,
    out_dir: str | Path,
    seed: int | None = None,
    n_frames: int | None = None,
    jpeg_quality: int = 95,
    show_progress: bool = True,
    layout: str = LAYOUTS[0],
    routes: str = ROUTE_MODES[0],
    targets: tuple[str, ...] = ("car",),
) -> list[SequenceInfo]:
    """Render ``n_sequences`` sequences of ``scenario`` into ``out_dir`` in ``layout`` (one of
    :data:`LAYOUTS`; see the module docstring); ``routes`` (one of :data:`ROUTE_MODES`) and
    ``targets`` choose random manoeuvres instead of the scenario's own route."""
    from tqdm import tqdm

    if routes not in ROUTE_MODES:
        raise ValueError(f"export_dataset: unknown routes {routes!r} (known: {', '.join(ROUTE_MODES)})")
    if layout not in LAYOUTS:
        raise ValueError(f"export_dataset: unknown layout {layout!r} (known: {', '.join(LAYOUTS)})")
    at_least("export_dataset: n_sequences", n_sequences, 1)
    if not 1 <= jpeg_quality <= 100:
        raise ValueError(f"export_dataset: jpeg_quality must be in 1..100, got {jpeg_quality}")
    n = scenario.n_frames if n_frames is None else int(n_frames)
    if n < 2:
        raise ValueError(f"export_dataset: a sequence needs at least 2 frames, got {n}")
    seed = scenario.seed if seed is None else int(seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    infos: list[SequenceInfo] = []
    with tqdm(total=n * n_sequences, unit="frame", disable=not show_progress, desc=scenario.id) as bar:
        for i in range(n_sequences):
            sc, world_seed, start, chase_spec = _sequence_setup(scenario, seed, i, n, routes, tuple(targets))
            name = f"{scenario.id}_{i:03d}"
            world = World(sc, world_seed)
            flags = render_sequence(
                world,
                ChaseCamera(world, chase_spec),
                SequencePaths.for_layout(layout, out, name),
                n,
                start,
                jpeg_quality,
                bar,
            )
            infos.append(
                SequenceInfo(
                    name, n, world_seed, start, chase_spec, flags, sc.target.kind, sc.target.path.type
                )
            )
            log.info(
                "%s: %d frames, attributes %s", name, n, " ".join(a for a in ATTRIBUTES if flags[a]) or "-"
            )
    with open(out / "attributes.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["sequence", "frames", *ATTRIBUTES])
        for info in infos:
            w.writerow([info.name, info.n_frames, *(info.attributes[a] for a in ATTRIBUTES)])
    intr = World(scenario).intrinsics
    meta = {
        "format": layout,
        "scenario": scenario.id,
        "seed": seed,
        "routes": routes,
        "fps": scenario.camera.fps,
        "intrinsics": to_dict(intr),
        "box_convention": "x,y,w,h; 0-based pixels; top-left corner; clipped to the image; NaN = not visible",
        "attributes": list(ATTRIBUTES),
        "sequences": [
            {
                "name": s.name,
                "frames": s.n_frames,
                "world_seed": s.world_seed,
                "start_s": s.start_s,
                "chase": to_dict(s.chase),
                "target_kind": s.target_kind,
                "route_type": s.route_type,
            }
            for s in infos
        ],
    }
    (out / "dataset.json").write_text(json.dumps(meta, indent=2) + "\n")
    return infos
