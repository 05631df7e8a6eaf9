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
* ImageNet VID (ILSVRC2015): ``root/Annotations/VID/<split>/<...>/<snippet>/NNNNNN.xml``, one
  file per frame with an ``<object>`` (``trackid``, ``bndbox`` xmin / ymin / xmax / ymax) per
  visible target; one trajectory per (snippet, trackid), split where the track is missing.

Visual training needs the images too: :func:`got10k_sequences`, :func:`lasot_sequences` and
:func:`vid_sequences` return the same runs, in the same order, as
:class:`~pvtpp.data.base.Sequence` s whose frames are the layout's image files (GOT-10k
``<sequence>/NNNNNNNN.jpg``, LaSOT ``<sequence>/img/NNNNNNNN.jpg``, VID
``root/Data/VID/<split>/<...>/<snippet>/NNNNNN.JPEG``); a sequence with fewer images than
annotated frames raises.

Malformed files raise :class:`TrainingSetError` naming the file and line.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pvtpp.data.base import ImageFileFrames, Sequence

__all__ = [
    "TrainingSetError",
    "got10k_sequences",
    "lasot_sequences",
    "read_got10k",
    "read_lasot",
    "read_pysot_json",
    "read_vid",
    "split_valid",
    "split_valid_runs",
    "vid_sequences",
]

#: a run of valid frames: (its first frame's index in the sequence, its T × 4 boxes)
Run = tuple[int, np.ndarray]


class TrainingSetError(ValueError):
    """A training-set file that cannot be read; the message names the file (and line)."""


def split_valid_runs(boxes: np.ndarray, valid: np.ndarray, min_len: int = 2) -> list[Run]:
    """Contiguous runs of ``valid`` frames with positive-size finite boxes, at least ``min_len``
    long, each with the index of its first frame."""
    ok = valid & np.all(np.isfinite(boxes), axis=1) & (boxes[:, 2] > 0) & (boxes[:, 3] > 0)
    runs, start = [], None
    for i, flag in enumerate([*ok.tolist(), False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            if i - start >= min_len:
                runs.append((start, boxes[start:i].copy()))
            start = None
    return runs


def split_valid(boxes: np.ndarray, valid: np.ndarray, min_len: int = 2) -> list[np.ndarray]:
    """Contiguous runs of ``valid`` frames with positive-size finite boxes, at least ``min_len`` long."""
    return [b for _, b in split_valid_runs(boxes, valid, min_len)]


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


def _sequence(folder: Path, flag_files: list[str], min_len: int) -> list[Run]:
    gt = folder / "groundtruth.txt"
    boxes = _read_rows(gt, 4)
    absent = np.zeros(len(boxes), dtype=bool)
    for name in flag_files:
        absent |= _flags(folder / name, len(boxes))
    return split_valid_runs(boxes, ~absent, min_len)


#: one annotated video of a layout: (its name, its image paths in frame order, its runs)
Video = tuple[str, Callable[[], list[Path]], list[Run]]

_JPEG = (".jpg", ".jpeg")


def _images(folder: Path) -> Callable[[], list[Path]]:
    return lambda: sorted(p for p in folder.iterdir() if p.suffix.lower() in _JPEG) if folder.is_dir() else []


def _got10k_videos(root: str | Path, split: str, min_len: int) -> list[Video]:
    base = Path(root) / split
    if not base.is_dir():
        raise TrainingSetError(f"{base}: no GOT-10k split folder")
    folders = sorted(p for p in base.iterdir() if (p / "groundtruth.txt").is_file())
    videos = [(f.name, _images(f), _sequence(f, ["absence.label"], min_len)) for f in folders]
    if not any(runs for _, _, runs in videos):
        raise TrainingSetError(f"{base}: no sequences with groundtruth.txt found")
    return videos


def _lasot_videos(root: str | Path, min_len: int) -> list[Video]:
    base = Path(root)
    if not base.is_dir():
        raise TrainingSetError(f"{base}: no LaSOT root folder")
    flags = ["full_occlusion.txt", "out_of_view.txt"]
    gts = sorted(base.glob("*/*/groundtruth.txt"))
    videos = [(g.parent.name, _images(g.parent / "img"), _sequence(g.parent, flags, min_len)) for g in gts]
    if not any(runs for _, _, runs in videos):
        raise TrainingSetError(f"{base}: no <class>/<sequence>/groundtruth.txt found")
    return videos


def _vid_box(obj: ET.Element, path: Path) -> tuple[str, list[float]]:
    try:
        track = (obj.findtext("trackid") or "").strip()
        bb = obj.find("bndbox")
        x1, y1, x2, y2 = (float(bb.findtext(k)) for k in ("xmin", "ymin", "xmax", "ymax"))  # type: ignore[union-attr, arg-type]
    except (AttributeError, TypeError, ValueError):
        raise TrainingSetError(
            f"{path}: an <object> needs <trackid> and <bndbox> xmin/ymin/xmax/ymax"
        ) from None
    if not track:
        raise TrainingSetError(f"{path}: an <object> without <trackid>")
    return track, [x1, y1, x2 - x1, y2 - y1]


def _vid_videos(root: str | Path, split: str, min_len: int) -> list[Video]:
    ann = Path(root) / "Annotations" / "VID" / split
    if not ann.is_dir():
        raise TrainingSetError(f"{ann}: no ImageNet VID annotation folder")
    snippets = sorted({p.parent for p in ann.rglob("*.xml")})
    if not snippets:
        raise TrainingSetError(f"{ann}: no .xml annotations found")
    out: list[Video] = []
    for snippet in snippets:
        files = sorted(snippet.glob("*.xml"))
        tracks: dict[str, np.ndarray] = {}
        for i, path in enumerate(files):
            try:
                objects = ET.parse(path).getroot().findall("object")
            except ET.ParseError as exc:
                raise TrainingSetError(f"{path}: not an annotation XML: {exc}") from None
            for obj in objects:
                track, box = _vid_box(obj, path)
                tracks.setdefault(track, np.full((len(files), 4), np.nan))[i] = box
        rel = snippet.relative_to(ann)
        frames = Path(root) / "Data" / "VID" / split / rel
        runs = [
            r
            for t in sorted(tracks, key=int)
            for r in split_valid_runs(tracks[t], np.ones(len(files), bool), min_len)
        ]
        out.append((str(rel), _images(frames), runs))
    return out


def _boxes(videos: list[Video]) -> list[np.ndarray]:
    return [b for _, _, runs in videos for _, b in runs]


def _with_images(videos: list[Video], layout: str) -> list[Sequence]:
    out = []
    for name, images, runs in videos:
        if not runs:
            continue
        paths = images()
        need = max(start + len(b) for start, b in runs)
        if len(paths) < need:
            raise TrainingSetError(f"{layout} {name}: {len(paths)} images for {need} annotated frames")
        for start, b in runs:
            frames = ImageFileFrames(paths[start : start + len(b)])
            out.append(
                Sequence(f"{name}@{start}", b, frames=frames, source=f"{layout} {name} from frame {start}")
            )
    return out


def read_got10k(root: str | Path, split: str = "train", min_len: int = 2) -> list[np.ndarray]:
    return _boxes(_got10k_videos(root, split, min_len))


def read_lasot(root: str | Path, min_len: int = 2) -> list[np.ndarray]:
    return _boxes(_lasot_videos(root, min_len))


def read_vid(root: str | Path, split: str = "train", min_len: int = 2) -> list[np.ndarray]:
    return _boxes(_vid_videos(root, split, min_len))


def got10k_sequences(root: str | Path, split: str = "train", min_len: int = 2) -> list[Sequence]:
    """:func:`read_got10k`'s runs with their images."""
    return _with_images(_got10k_videos(root, split, min_len), "GOT-10k")


def lasot_sequences(root: str | Path, min_len: int = 2) -> list[Sequence]:
    """:func:`read_lasot`'s runs with their images."""
    return _with_images(_lasot_videos(root, min_len), "LaSOT")


def vid_sequences(root: str | Path, split: str = "train", min_len: int = 2) -> list[Sequence]:
    """:func:`read_vid`'s runs with their images."""
    return _with_images(_vid_videos(root, split, min_len), "VID")
