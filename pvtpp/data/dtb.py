"""DTB70 (Li and Yeung, AAAI 2017) layout: ``<root>/<video>/groundtruth_rect.txt`` and ``<root>/<video>/img/``.

Annotations are comma-separated ``x,y,w,h`` rows. The release ships no machine-readable attribute
file, and the e-LAE toolkit evaluates DTB70 without attributes; neither do we.
"""

from __future__ import annotations

from pathlib import Path

from pvtpp.data.base import Dataset, DatasetError, Sequence, export_name, image_frames, read_annotation

__all__ = ["load_dtb70"]


def load_dtb70(root: str | Path) -> Dataset:
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder")
    files = sorted(
        d / "groundtruth_rect.txt" for d in root.iterdir() if (d / "groundtruth_rect.txt").is_file()
    )
    if not files:
        raise DatasetError(f"{root}: not a DTB70 dataset (no <video>/groundtruth_rect.txt)")
    seqs = []
    for f in files:
        gt = read_annotation(f)
        frames = image_frames(f.parent / "img", len(gt), str(f))
        seqs.append(Sequence(f.parent.name, gt, 30.0, frozenset(), None, None, frames, str(f)))
    return Dataset(export_name(root, "DTB70") or "DTB70", tuple(seqs), str(root))
