"""A plain folder of ``<video>.txt`` annotation files.

Each file holds one ``x,y,w,h`` row per frame (comma or whitespace separated). Optional extras:

* ``<video>.absent.txt``: one 0/1 flag per frame, 1 where the target is absent (those frames are
  removed from scoring, the frame count stays the denominator, as the toolkit does for its
  ``absent`` flag);
* ``attributes.json``: ``{"<video>": ["attr", ...], ...}``.
"""

from __future__ import annotations

import json
from pathlib import Path

from pvtpp.data.base import Dataset, DatasetError, Sequence, read_annotation, read_flags

__all__ = ["load_folder"]

_ABSENT = ".absent.txt"


def load_folder(root: str | Path, fps: float = 30.0) -> Dataset:
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder")
    files = sorted(p for p in root.glob("*.txt") if p.is_file() and not p.name.endswith(_ABSENT))
    if not files:
        raise DatasetError(f"{root}: no <video>.txt annotation files")
    attributes: dict[str, list[str]] = {}
    att_file = root / "attributes.json"
    if att_file.is_file():
        try:
            attributes = json.loads(att_file.read_text())
        except json.JSONDecodeError as exc:
            raise DatasetError(f"{att_file}: not valid JSON: {exc}") from exc
        if not isinstance(attributes, dict) or not all(
            isinstance(v, list) and all(isinstance(a, str) for a in v) for v in attributes.values()
        ):
            raise DatasetError(f"{att_file}: expected {{video: [attribute, ...]}}")
        names = {f.stem for f in files}
        unknown = sorted(set(attributes) - names)
        if unknown:
            raise DatasetError(f"{att_file}: attributes for unknown videos {unknown}")
    seqs = []
    for f in files:
        gt = read_annotation(f)
        absent_file = root / (f.stem + _ABSENT)
        visible = None
        if absent_file.is_file():
            visible = read_flags(absent_file, expected=len(gt)) == 0
        seqs.append(
            Sequence(f.stem, gt, fps, frozenset(attributes.get(f.stem, ())), visible, None, None, str(f))
        )
    return Dataset(root.name or "folder", tuple(seqs), str(root))
