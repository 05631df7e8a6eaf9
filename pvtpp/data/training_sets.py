"""Box trajectories from training-set layouts: PySOT ``train.json``, GOT-10k and LaSOT folders.

Motion-only training needs only the ground-truth boxes. Each reader returns a list of
``T × 4`` float arrays (``[x, y, w, h]``, top-left and size in px), one per contiguous run of valid
frames: a frame whose box is missing, absent, occluded or has no area splits the trajectory.

* PySOT ``train.json`` (``training_dataset/*/gen_json.py``):
  ``{video: {track: {frame_key: [x1, y1, x2, y2]}}}``, frame keys zero-padded integers
  (``%08d`` for GOT-10k / LaSOT, ``%06d`` for VID). Missing frame numbers split the run.
* GOT-10k: ``root/<split>/<sequence>/groundtruth.txt`` (``x,y,w,h`` per line), optional
  ``absence.label`` (1 = absent).
* LaSOT: ``root/<class>/<class-n>/groundtruth.txt`` with ``full_occlusion.txt`` and
  ``out_of_view.txt`` (comma-separated 0/1 flags).

Malformed files raise :class:`TrainingSetError` naming the file and line.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["TrainingSetError", "read_got10k", "read_lasot", "read_pysot_json", "split_valid"]


class TrainingSetError(ValueError):
    """A training-set file that cannot be read; the message names the file (and line)."""


def split_valid(boxes: np.ndarray, valid: np.ndarray, min_len: int = 2) -> list[np.ndarray]:
    """Contiguous runs of ``valid`` frames with positive-size finite boxes, at least ``min_len`` long."""
    ok = valid & np.all(np.isfinite(boxes), axis=1) & (boxes[:, 2] > 0) & (boxes[:, 3] > 0)
    runs, start = [], None
    for i, flag in enumerate([*ok.tolist(), False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            if i - start >= min_len:
                runs.append(boxes[start:i].copy())
            start = None
    return runs


def read_pysot_json(path: str | Path, min_len: int = 2) -> list[np.ndarray]:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise TrainingSetError(f"{path}: cannot read PySOT train.json: {exc}") from exc
    if not isinstance(data, dict):
        raise TrainingSetError(f"{path}: expected a mapping of videos at the top")
    out: list[np.ndarray] = []
    for video, tracks in sorted(data.items()):
        if not isinstance(tracks, dict):
            raise TrainingSetError(f"{path}: video {video!r}: expected a mapping of tracks")
        for track, frames in sorted(tracks.items()):
            where = f"{path}: video {video!r} track {track!r}"
            if not isinstance(frames, dict):
                raise TrainingSetError(f"{where}: expected a mapping of frames")
            items = []
            for key, box in frames.items():
                try:
                    idx = int(key)
                except ValueError:
                    raise TrainingSetError(f"{where}: frame key {key!r} is not an integer") from None
                if not (isinstance(box, list) and len(box) == 4):
                    raise TrainingSetError(f"{where} frame {key}: expected [x1, y1, x2, y2], got {box!r}")
                items.append((idx, box))
            if not items:
                continue
            items.sort()
            first, last = items[0][0], items[-1][0]
            boxes = np.full((last - first + 1, 4), np.nan)
            for idx, (x1, y1, x2, y2) in items:
                boxes[idx - first] = (x1, y1, x2 - x1, y2 - y1)
            out.extend(split_valid(boxes, np.ones(len(boxes), dtype=bool), min_len))
    return out


def _read_rows(path: Path, ncols: int) -> np.ndarray:
    rows = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        parts = line.replace("\t", ",").replace(" ", ",").split(",")
        parts = [p for p in parts if p]
        if len(parts) != ncols:
            raise TrainingSetError(f"{path}:{lineno}: expected {ncols} values, got {line!r}")
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise TrainingSetError(f"{path}:{lineno}: not a number in {line!r}") from None
    return np.asarray(rows, dtype=np.float64).reshape(-1, ncols)


def _flags(path: Path, n: int) -> np.ndarray:
    if not path.exists():
        return np.zeros(n, dtype=bool)
    text = path.read_text().replace("\n", ",")
    try:
        vals = [int(float(v)) for v in text.split(",") if v.strip()]
    except ValueError:
        raise TrainingSetError(f"{path}: flags must be 0/1 values") from None
    if len(vals) != n:
        raise TrainingSetError(f"{path}: {len(vals)} flags for {n} frames")
    return np.asarray(vals, dtype=bool)


def _sequence(folder: Path, flag_files: list[str], min_len: int) -> list[np.ndarray]:
    gt = folder / "groundtruth.txt"
    boxes = _read_rows(gt, 4)
    absent = np.zeros(len(boxes), dtype=bool)
    for name in flag_files:
        absent |= _flags(folder / name, len(boxes))
    return split_valid(boxes, ~absent, min_len)


def read_got10k(root: str | Path, split: str = "train", min_len: int = 2) -> list[np.ndarray]:
    base = Path(root) / split
    if not base.is_dir():
        raise TrainingSetError(f"{base}: no GOT-10k split folder")
    out: list[np.ndarray] = []
    for folder in sorted(p for p in base.iterdir() if (p / "groundtruth.txt").is_file()):
        out.extend(_sequence(folder, ["absence.label"], min_len))
    if not out:
        raise TrainingSetError(f"{base}: no sequences with groundtruth.txt found")
    return out


def read_lasot(root: str | Path, min_len: int = 2) -> list[np.ndarray]:
    base = Path(root)
    if not base.is_dir():
        raise TrainingSetError(f"{base}: no LaSOT root folder")
    out: list[np.ndarray] = []
    for gt in sorted(base.glob("*/*/groundtruth.txt")):
        out.extend(_sequence(gt.parent, ["full_occlusion.txt", "out_of_view.txt"], min_len))
    if not out:
        raise TrainingSetError(f"{base}: no <class>/<sequence>/groundtruth.txt found")
    return out
