"""Open a dataset root by format name, or detect the format from the layout."""

from __future__ import annotations

from pathlib import Path

from pvtpp.data.base import Dataset, DatasetError

__all__ = ["FORMATS", "detect_format", "open_dataset"]


#: the on-disk layouts; each is a dataset loader in :data:`pvtpp.registries.DATASETS` (``root -> Dataset``)
FORMATS = ("uav123", "uav20l", "dtb70", "uavdt", "folder")


def detect_format(root: str | Path) -> str:
    """The layout of ``root``: one of :data:`FORMATS`; raises :class:`DatasetError` if none fits."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: dataset root is not a folder")
    anno = root / "anno"
    if anno.is_dir():
        if any(anno.glob("*_gt.txt")):
            return "uavdt"
        if (anno / "UAV20L").is_dir() and not (anno / "UAV123").is_dir():
            return "uav20l"
        if (anno / "UAV123").is_dir():
            return "uav123"
        if any(anno.glob("*.txt")):
            return "uav20l" if "20l" in root.name.lower() else "uav123"
    if any((d / "groundtruth_rect.txt").is_file() for d in root.iterdir() if d.is_dir()):
        return "dtb70"
    if any(root.glob("*.txt")):
        return "folder"
    raise DatasetError(
        f"{root}: unknown dataset layout (expected UAV123/UAV20L anno/, UAVDT anno/*_gt.txt,"
        " DTB70 <video>/groundtruth_rect.txt, or a folder of <video>.txt)"
    )


def open_dataset(root: str | Path, format: str | None = None) -> Dataset:
    """Load the dataset at ``root`` (``format`` one of :data:`FORMATS`, or None to detect it)."""
    from pvtpp.registries import DATASETS

    fmt = (format or detect_format(root)).lower()
    if fmt not in FORMATS:
        raise DatasetError(f"unknown dataset format {format!r} (known: {', '.join(FORMATS)})")
    return DATASETS.load(fmt)(Path(root))
