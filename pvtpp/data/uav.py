"""UAV123 and UAV20L (Mueller et al., ECCV 2016) annotation layouts.

Two layouts are read:

* the official release: ``<root>/anno/UAV123/<video>.txt`` (``anno/UAV20L`` for UAV20L), with the
  attribute flags in ``anno/UAV123/att/<video>.txt`` and images in ``data_seq/UAV123/<video>/``;
* the e-LAE toolkit's flat copy: ``<root>/anno/<video>.txt``, images in ``<root>/data_seq/<video>/``,
  optional attribute flags in ``<root>/anno/att/<video>.txt``.

Annotations are comma-separated ``x,y,w,h`` rows; ``NaN`` rows (target fully occluded or out of view)
are kept and scored as the toolkit does. The attribute file is one row of 12 0/1 flags in the order
of :data:`UAV123_ATTRIBUTES`. The sequences are the annotation files, sorted by name; images are
attached when an image folder with at least as many images exists (evaluation never needs them).
"""

from __future__ import annotations

from pathlib import Path

from pvtpp.data.base import (
    Dataset,
    DatasetError,
    Sequence,
    export_name,
    image_frames,
    read_annotation,
    read_attributes,
)

__all__ = ["UAV123_ATTRIBUTES", "load_uav20l", "load_uav123"]

#: attribute order of the UAV123 ``att`` files
UAV123_ATTRIBUTES = ("SV", "ARC", "LR", "FM", "FOC", "POC", "OV", "BC", "IV", "VC", "CM", "SOB")


def _load(root: str | Path, subset: str) -> Dataset:
    root = Path(root)
    anno = root / "anno" / subset
    images = root / "data_seq" / subset
    if not anno.is_dir():
        anno = root / "anno"
        images = root / "data_seq"
    if not anno.is_dir():
        raise DatasetError(f"{root}: not a {subset} dataset (no anno/ or anno/{subset}/ folder)")
    files = sorted(p for p in anno.glob("*.txt") if p.is_file())
    if not files:
        raise DatasetError(f"{anno}: no <video>.txt annotation files")
    att_dir = anno / "att"
    seqs = []
    for f in files:
        gt = read_annotation(f)
        att_file = att_dir / f.name
        attrs = read_attributes(att_file, UAV123_ATTRIBUTES) if att_file.is_file() else frozenset()
        frames = image_frames(images / f.stem, len(gt), str(f))
        seqs.append(Sequence(f.stem, gt, 30.0, attrs, None, None, frames, str(f)))
    name = export_name(root, subset) or subset
    return Dataset(name, tuple(seqs), str(root), UAV123_ATTRIBUTES if att_dir.is_dir() else ())


def load_uav123(root: str | Path) -> Dataset:
    """UAV123 (123 sequences at 30 fps)."""
    return _load(root, "UAV123")


def load_uav20l(root: str | Path) -> Dataset:
    """UAV20L (20 long sequences at 30 fps)."""
    return _load(root, "UAV20L")
