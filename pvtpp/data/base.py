"""The dataset contract: a dataset is a named, ordered collection of annotated sequences.

A :class:`Sequence` carries what evaluation needs (ground-truth boxes, optional per-frame
visibility, attributes) and, optionally, a :class:`FrameSource` that reads its images (the online
runner needs frames; evaluation never does).

Ground truth
------------
``gt_xywh`` is an ``(N, 4)`` float64 array of top-left x, y, width, height in pixels, one row per
frame. Rows may contain NaN (UAV123 marks frames whose target is fully occluded or out of view
that way) or non-positive values; the metrics treat such frames exactly as the e-LAE toolkit does
(see ``docs/benchmark.md``), so loaders keep them as they are.

``visible`` is the toolkit's ``absent`` flag, the other way round: ``visible[i]`` is False where the
dataset says the target is absent. Evaluation removes those frames from both trajectories and
keeps the full frame count as the denominator (as the toolkit does). None: no such flag.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from pvtpp.fieldchecks import positive

__all__ = [
    "Dataset",
    "DatasetError",
    "FrameSource",
    "ImageFileFrames",
    "Sequence",
    "export_name",
    "image_frames",
    "read_annotation",
    "read_attributes",
    "read_flags",
]

log = logging.getLogger(__name__)


class DatasetError(ValueError):
    """A dataset that cannot be read; the message names the file (and row) at fault."""


@runtime_checkable
class FrameSource(Protocol):
    """Random access to a sequence's frames (H x W x 3 uint8 BGR)."""

    def __len__(self) -> int: ...

    def read(self, index: int) -> np.ndarray: ...


class ImageFileFrames:
    """Frames read from image files with OpenCV (imported on first read)."""

    def __init__(self, paths: Iterable[str | Path]) -> None:
        self.paths = tuple(Path(p) for p in paths)

    def __len__(self) -> int:
        return len(self.paths)

    def read(self, index: int) -> np.ndarray:
        import cv2

        if not 0 <= index < len(self.paths):
            raise IndexError(f"frame {index} out of range (0..{len(self.paths) - 1})")
        img = cv2.imread(str(self.paths[index]), cv2.IMREAD_COLOR)
        if img is None:
            raise DatasetError(f"{self.paths[index]}: cannot read image")
        return img


@dataclass(frozen=True, eq=False)
class Sequence:
    """One annotated video."""

    name: str
    gt_xywh: np.ndarray
    fps: float = 30.0
    attributes: frozenset[str] = frozenset()
    visible: np.ndarray | None = None
    image_size_px: tuple[int, int] | None = None  # (width, height)
    frames: FrameSource | None = None
    source: str = ""  # the annotation file, for error messages

    def __post_init__(self) -> None:
        gt = np.asarray(self.gt_xywh, dtype=np.float64)
        where = self.source or self.name
        if gt.ndim != 2 or gt.shape[1] != 4 or gt.shape[0] == 0:
            raise DatasetError(f"{where}: ground truth must be a non-empty N x 4 array, got {gt.shape}")
        gt.setflags(write=False)
        object.__setattr__(self, "gt_xywh", gt)
        if self.visible is not None:
            vis = np.asarray(self.visible, dtype=bool)
            if vis.shape != (gt.shape[0],):
                raise DatasetError(
                    f"{where}: visibility flags have {vis.shape[0] if vis.ndim else 0} rows,"
                    f" ground truth has {gt.shape[0]}"
                )
            vis.setflags(write=False)
            object.__setattr__(self, "visible", vis)
        positive(f"{where}: fps", self.fps, error=DatasetError)
        if self.frames is not None and len(self.frames) < gt.shape[0]:
            raise DatasetError(f"{where}: {gt.shape[0]} annotated frames but only {len(self.frames)} images")
        object.__setattr__(self, "attributes", frozenset(self.attributes))

    @property
    def n_frames(self) -> int:
        return int(self.gt_xywh.shape[0])

    @property
    def has_frames(self) -> bool:
        return self.frames is not None

    def frame(self, index: int) -> np.ndarray:
        """Image ``index`` (BGR uint8); raises :class:`DatasetError` for annotation-only sequences."""
        if self.frames is None:
            raise DatasetError(f"sequence {self.name!r} has no images (annotation-only dataset)")
        return self.frames.read(index)


@dataclass(frozen=True, eq=False)
class Dataset:
    """An ordered collection of sequences with unique names."""

    name: str
    sequences: tuple[Sequence, ...]
    root: str = ""
    attribute_names: tuple[str, ...] = ()
    _by_name: Mapping[str, Sequence] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        seqs = tuple(self.sequences)
        object.__setattr__(self, "sequences", seqs)
        by_name: dict[str, Sequence] = {}
        for s in seqs:
            if s.name in by_name:
                raise DatasetError(f"{self.root or self.name}: two sequences named {s.name!r}")
            by_name[s.name] = s
        object.__setattr__(self, "_by_name", by_name)
        if not self.attribute_names:
            names = sorted({a for s in seqs for a in s.attributes})
            object.__setattr__(self, "attribute_names", tuple(names))

    def __iter__(self) -> Iterator[Sequence]:
        return iter(self.sequences)

    def __len__(self) -> int:
        return len(self.sequences)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Sequence:
        try:
            return self._by_name[name]
        except KeyError:
            raise DatasetError(f"dataset {self.name!r} has no sequence {name!r}") from None

    def names(self) -> list[str]:
        return [s.name for s in self.sequences]

    def subset(self, names: Iterable[str]) -> Dataset:
        wanted = list(names)
        return Dataset(self.name, tuple(self[n] for n in wanted), self.root, self.attribute_names)

    def with_attribute(self, attribute: str) -> list[Sequence]:
        return [s for s in self.sequences if attribute in s.attributes]


_SPLIT = re.compile(r"[,\s]+")


def read_annotation(path: str | Path, columns: int = 4) -> np.ndarray:
    """Read a box annotation file: one row per frame, comma and/or whitespace separated.

    ``NaN`` entries are kept (as float NaN). Empty trailing lines are ignored; an empty line in the
    middle, a row with the wrong number of values or a value that is not a number raises
    :class:`DatasetError` naming the file and the 1-based row.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise DatasetError(f"{p}: cannot read annotation file: {exc.strerror}") from exc
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise DatasetError(f"{p}: annotation file is empty")
    out = np.empty((len(lines), columns), dtype=np.float64)
    for i, line in enumerate(lines):
        parts = [t for t in _SPLIT.split(line.strip()) if t]
        if len(parts) != columns:
            raise DatasetError(f"{p}: row {i + 1}: expected {columns} values, got {len(parts)}: {line!r}")
        try:
            out[i] = [float(t) for t in parts]
        except ValueError:
            raise DatasetError(f"{p}: row {i + 1}: not a number in {line!r}") from None
        if np.isinf(out[i]).any():
            raise DatasetError(f"{p}: row {i + 1}: infinite value in {line!r}")
    return out


def read_flags(path: str | Path, expected: int | None = None) -> np.ndarray:
    """Read 0/1 flags (one per line, or one comma/space separated row); returns int8."""
    p = Path(path)
    try:
        tokens = [t for t in _SPLIT.split(p.read_text().strip()) if t]
    except OSError as exc:
        raise DatasetError(f"{p}: cannot read flag file: {exc.strerror}") from exc
    try:
        vals = np.array([int(float(t)) for t in tokens], dtype=np.int64)
    except ValueError:
        raise DatasetError(f"{p}: flags must be 0 or 1") from None
    if vals.size and not np.isin(vals, (0, 1)).all():
        bad = int(np.flatnonzero(~np.isin(vals, (0, 1)))[0])
        raise DatasetError(f"{p}: value {bad + 1} is {vals[bad]}, flags must be 0 or 1")
    if expected is not None and vals.size != expected:
        raise DatasetError(f"{p}: expected {expected} flags, got {vals.size}")
    return vals.astype(np.int8)


def read_attributes(path: str | Path, names: tuple[str, ...]) -> frozenset[str]:
    """The attributes of ``names`` whose 0/1 flag in ``path`` is 1 (one flag per name, in that order)."""
    flags = read_flags(path, expected=len(names))
    return frozenset(a for a, v in zip(names, flags) if v)


_IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")


def image_frames(folder: Path, n_annotated: int, where: str) -> ImageFileFrames | None:
    """Images of ``folder`` (sorted) if there are enough of them, else None (with a log line)."""
    if not folder.is_dir():
        return None
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
    if len(paths) < n_annotated:
        log.warning(
            "%s: %d images for %d annotated frames; images not attached", where, len(paths), n_annotated
        )
        return None
    return ImageFileFrames(paths[:n_annotated])


def export_name(root: Path, layout: str) -> str | None:
    """For the simulator's export (``flight-sim dataset`` writes a ``dataset.json`` naming its
    scenario): ``flight-sim <scenario> (<layout> layout)``, so reports and plots are titled by what
    it is; None for any other dataset."""
    import json

    try:
        meta = json.loads((Path(root) / "dataset.json").read_text())
    except (OSError, ValueError):
        return None
    scenario = meta.get("scenario") if isinstance(meta, dict) else None
    return f"flight-sim {scenario} ({layout} layout)" if isinstance(scenario, str) else None
