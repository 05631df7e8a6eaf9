"""UAVDT single-object benchmark (Du et al., ECCV 2018) layout.

``<root>/anno/<video>_gt.txt`` (comma-separated ``x,y,w,h``), images in ``<root>/data_seq/<video>/``,
and, when present, per-sequence attribute flags ``<root>/anno/att/<video>_att.txt`` (or
``anno/<video>_att.txt``): 8 0/1 flags in the order of :data:`UAVDT_ATTRIBUTES`. The video name is
the file name without ``_gt``. The e-LAE toolkit takes the first 50 sorted sequences; the SOT
release has exactly 50, and we take every annotation file found.
"""

from __future__ import annotations

from pathlib import Path

from pvtpp.data.base import Dataset, DatasetError, Sequence, image_frames, read_annotation, read_attributes

__all__ = ["UAVDT_ATTRIBUTES", "load_uavdt"]

#: background clutter, camera rotation, object rotation, small object, illumination variation,
#: object blur, scale variation, large occlusion
UAVDT_ATTRIBUTES = ("BC", "CR", "OR", "SO", "IV", "OB", "SV", "LO")


def load_uavdt(root: str | Path) -> Dataset:
    root = Path(root)
    anno = root / "anno"
    files = sorted(anno.glob("*_gt.txt")) if anno.is_dir() else []
    if not files:
        raise DatasetError(f"{root}: not a UAVDT dataset (no anno/<video>_gt.txt files)")
    seqs = []
    any_att = False
    for f in files:
        name = f.name[: -len("_gt.txt")]
        gt = read_annotation(f)
        attrs: frozenset[str] = frozenset()
        for att in (anno / "att" / f"{name}_att.txt", anno / f"{name}_att.txt"):
            if att.is_file():
                attrs = read_attributes(att, UAVDT_ATTRIBUTES)
                any_att = True
                break
        frames = image_frames(root / "data_seq" / name, len(gt), str(f))
        seqs.append(Sequence(name, gt, 30.0, attrs, None, None, frames, str(f)))
    return Dataset("UAVDT", tuple(seqs), str(root), UAVDT_ATTRIBUTES if any_att else ())
