"""The simulator's rendered sequences (``flight-sim dataset`` exports) for tracker training and evaluation.

An export (see ``flight_sim.scene.dataset``; this package never imports the simulator, it reads the
files) is a DTB70 folder with more per sequence: ``frames.csv`` (visibility and the visible share
of the target, per frame), ``lookalikes.csv`` (the boxes of look-alike distractors in the image,
per frame) and, in ``dataset.json``, each sequence's target kind and route type.

:func:`load_renders` returns the plain :class:`~pvtpp.data.base.Dataset` (evaluation, the
``sim-renders-v1`` dataset id); :func:`load_render_training_set` returns :class:`RenderedSequence` s
with what training needs besides the ground truth: the visible share (a template must show the
target, a search may show part of it) and the look-alike boxes (pysot-style hard negatives).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pvtpp.data.base import Dataset, DatasetError, Sequence
from pvtpp.data.dtb import load_dtb70

__all__ = ["RenderedSequence", "load_render_training_set", "load_renders"]


@dataclass(frozen=True, eq=False)
class RenderedSequence:
    """One rendered sequence: frames and ground truth, visible share per frame, look-alike boxes."""

    sequence: Sequence
    target_kind: str
    route_type: str
    #: per frame, the share of the target's silhouette that is visible (0..1)
    visible_fraction: np.ndarray
    #: per frame (0-based), the look-alike boxes in the image (K x 4: x, y, w, h in pixels)
    lookalikes: tuple[np.ndarray, ...]


def _meta(root: Path) -> dict:
    meta_file = root / "dataset.json"
    try:
        meta = json.loads(meta_file.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{meta_file}: not a flight-sim dataset export ({exc})") from exc
    if (
        not isinstance(meta, dict)
        or meta.get("format") != "dtb70"
        or not isinstance(meta.get("sequences"), list)
    ):
        raise DatasetError(f"{meta_file}: not a flight-sim export in the DTB70 layout")
    return meta


def load_renders(root: str | Path) -> Dataset:
    """The export at ``root`` as a dataset (the DTB70 reader, after checking ``dataset.json``)."""
    _meta(Path(root))
    return load_dtb70(root)


def _read_csv(path: Path) -> list[dict[str, str]]:
    try:
        with open(path, newline="") as f:
            return list(csv.DictReader(f))
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read ({exc})") from exc


def _float(row: dict[str, str], key: str, where: str) -> float:
    try:
        return float(row[key])
    except (KeyError, TypeError, ValueError):
        raise DatasetError(f"{where}: bad or missing {key!r}") from None


def load_render_training_set(root: str | Path) -> tuple[RenderedSequence, ...]:
    """Every sequence of the export at ``root`` with its visible shares and look-alike boxes."""
    root = Path(root)
    meta = _meta(root)
    kinds = {s.get("name"): s for s in meta["sequences"] if isinstance(s, dict)}
    out = []
    for seq in load_dtb70(root).sequences:
        n = seq.n_frames
        frames_csv = root / seq.name / "frames.csv"
        rows = _read_csv(frames_csv)
        if len(rows) != n:
            raise DatasetError(f"{frames_csv}: {len(rows)} rows, the ground truth has {n}")
        vis = np.array(
            [_float(r, "visible_fraction", f"{frames_csv} row {i + 2}") for i, r in enumerate(rows)]
        )
        boxes: list[list[list[float]]] = [[] for _ in range(n)]
        alike_csv = root / seq.name / "lookalikes.csv"
        for i, r in enumerate(_read_csv(alike_csv) if alike_csv.exists() else []):
            where = f"{alike_csv} row {i + 2}"
            frame = int(_float(r, "frame", where)) - 1
            if not 0 <= frame < n:
                raise DatasetError(f"{where}: frame {frame + 1} outside 1..{n}")
            boxes[frame].append([_float(r, k, where) for k in ("x", "y", "w", "h")])
        info = kinds.get(seq.name, {})
        out.append(
            RenderedSequence(
                seq,
                str(info.get("target_kind", "car")),
                str(info.get("route_type", "")),
                vis,
                tuple(np.asarray(b, dtype=np.float64).reshape(-1, 4) for b in boxes),
            )
        )
    return tuple(out)
