"""Training trajectories from mission run folders (``data.source: flight-logs``).

A run folder (``mission run --out DIR``; ``benchmarks/flight_training_set.py`` flies a training set)
holds ``ground_truth.jsonl`` (every frame: the target's box, its and the vehicle's NED positions),
``flight_log.jsonl`` (the tracker's results with their times and the ground truth of their frames)
and ``camera.json`` (the camera's pinhole intrinsics). From them:

* **trajectories**, the target as the companion's predictor sees it: in the stabilised view
  (:mod:`pvtpp.stable_view`, the frame of ``companion.egomotion``): the ray from the vehicle to the
  target (``target_ned_m - vehicle_ned_m``) as azimuth and elevation, written as pixels through the
  camera's focal lengths, the reference direction the first frame's ray; the box size is the
  ground-truth box's. One trajectory per run of consecutive frames with the target fully in view
  (and a new one where the azimuth wraps: the target passing behind the reference direction);
* **the latency schedule**: the strides (frame-index gaps) between the flight's consecutive tracker
  results: under the latest-frame rule (:mod:`pvtpp.schedule`) a result made in ``t_done_s -
  t_start_s`` is followed by the frame that arrived meanwhile, so the gaps are the latency in frames
  as the predictor gets its inputs;
* **the tracker's noise**: per ACTIVE result whose box the companion accepted, its error against
  the ground truth of its frame, ``[Δcx / w_gt, Δcy / h_gt, log(w / w_gt), log(h / h_gt)]``, in blocks of
  consecutive results (a block ends at a result that is not used).

Bad input raises :class:`~pvtpp.records.raw.RawFormatError` naming the file (and the line).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pvtpp.records.flightlog import FlightRecord, read_flight_log
from pvtpp.records.mission import (
    CAMERA,
    FLIGHT_LOG,
    GROUND_TRUTH,
    CameraPinhole,
    read_camera,
    read_truth_lines,
)
from pvtpp.records.raw import RawFormatError
from pvtpp.stable_view import StableView, direction_angles
from pvtpp.types import Box

__all__ = [
    "FlightData",
    "find_runs",
    "read_flight_data",
    "result_strides",
    "stabilised_trajectories",
    "tracker_residuals",
]


@dataclass(frozen=True)
class FlightData:
    """What the runs give the sampler: trajectories (``T × 4`` xywh, stabilised pixels), the result
    strides (frames) and the tracker-error blocks (``B × 4``)."""

    trajectories: list[np.ndarray]
    strides_frames: tuple[int, ...]
    residuals: tuple[np.ndarray, ...]
    runs: tuple[Path, ...]


def find_runs(path: str | Path) -> list[Path]:
    """``path`` if it is a run folder (it has ``flight_log.jsonl``), else the run folders under it,
    sorted; none raises naming ``path``."""
    root = Path(path)
    if (root / FLIGHT_LOG).is_file():
        return [root]
    if not root.is_dir():
        raise RawFormatError(f"{root}: no such run folder or folder of run folders")
    # os.walk follows linked folders (a training set assembled from links to run folders)
    runs = sorted(Path(d) for d, _, files in os.walk(root, followlinks=True) if FLIGHT_LOG in files)
    if not runs:
        raise RawFormatError(f"{root}: no run folder (a folder with {FLIGHT_LOG}) in it")
    return runs


def stabilised_trajectories(path: str | Path, camera: CameraPinhole) -> list[np.ndarray]:
    """The target's stabilised boxes from a ``ground_truth.jsonl``, one array per run of consecutive
    frames with the target fully in view."""
    out: list[np.ndarray] = []
    rows: list[list[float]] = []
    view: StableView | None = None
    prev = -2
    for line, t in read_truth_lines(path):
        if t.visibility != "IN_VIEW" or t.box is None:
            continue
        if t.vehicle_ned_m is None:
            raise RawFormatError(f"{path}:{line}: no vehicle_ned_m: the ray to the target is unknown")
        ray = [a - b for a, b in zip(t.target_ned_m, t.vehicle_ned_m)]
        if not all(math.isfinite(v) for v in ray) or math.hypot(*ray) <= 0:
            raise RawFormatError(f"{path}:{line}: target_ned_m / vehicle_ned_m give no direction")
        if t.frame_index <= prev:
            raise RawFormatError(f"{path}:{line}: frame {t.frame_index} does not follow frame {prev}")
        if t.frame_index != prev + 1 and rows:
            out.append(np.asarray(rows))
            rows = []
        prev = t.frame_index
        az, el = direction_angles(*ray)
        if not rows:
            view = StableView(camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px, az, el)
        assert view is not None
        u, v = view.to_px(az, el)
        if rows and abs(u - rows[-1][0] - rows[-1][2] / 2) > math.pi * view.s_az_px:
            # the azimuth wrapped (the target passed behind the reference direction): a jump of a
            # full turn in pixels, not a motion; a new trajectory starts here
            out.append(np.asarray(rows))
            rows = []
            view = StableView(camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px, az, el)
            u, v = view.to_px(az, el)
        rows.append(list(Box.from_center((u, v, t.box.w_px, t.box.h_px)).to_xywh()))
    if rows:
        out.append(np.asarray(rows))
    return out


def result_strides(records: Sequence[FlightRecord]) -> list[int]:
    """Frame-index gaps between consecutive processed frames (each at least 1)."""
    return [
        b.frame_index - a.frame_index for a, b in zip(records, records[1:]) if b.frame_index > a.frame_index
    ]


def tracker_residuals(records: Sequence[FlightRecord], max_sizes: float) -> list[np.ndarray]:
    """Blocks of consecutive tracker errors against the ground truth (see the module docstring)."""
    blocks: list[np.ndarray] = []
    rows: list[list[float]] = []
    for r in records:
        box = r.box
        gt = None if r.gt_xywh is None else Box.from_xywh(r.gt_xywh)
        row = None
        if box is not None and gt is not None and gt.is_valid() and r.valid and r.status == "ACTIVE":
            row = [
                (box.cx_px - gt.cx_px) / gt.w_px,
                (box.cy_px - gt.cy_px) / gt.h_px,
                math.log(box.w_px / gt.w_px),
                math.log(box.h_px / gt.h_px),
            ]
            if max(abs(row[0]), abs(row[1])) > max_sizes:
                row = None
        if row is None:
            if rows:
                blocks.append(np.asarray(rows))
            rows = []
        else:
            rows.append(row)
    if rows:
        blocks.append(np.asarray(rows))
    return blocks


def read_flight_data(path: str | Path, max_residual_sizes: float = 1.0) -> FlightData:
    """Every run under ``path`` (:func:`find_runs`) read into :class:`FlightData`."""
    runs = find_runs(path)
    trajs: list[np.ndarray] = []
    strides: list[int] = []
    residuals: list[np.ndarray] = []
    for run in runs:
        camera = read_camera(run / CAMERA)
        trajs += stabilised_trajectories(run / GROUND_TRUTH, camera)
        records = read_flight_log(run / FLIGHT_LOG).records
        strides += result_strides(records)
        residuals += tracker_residuals(records, max_residual_sizes)
    if not trajs:
        raise RawFormatError(f"{path}: no frame with the target in view in {len(runs)} run(s)")
    return FlightData(trajs, tuple(strides), tuple(residuals), tuple(runs))
