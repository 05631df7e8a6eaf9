"""What a mission records and how it reads it back (``missions``, ``companion cle``).

Two line-oriented files per run, JSON objects one per line, flushed per record:

* ``ground_truth.jsonl`` — written by the runner from the simulator's zenoh streams, one
  :class:`FrameTruth` per camera frame: the target's ground-truth box and visibility, the target's
  and the vehicle's NED positions at the frame's exposure time.
* ``flight_log.jsonl`` — written by the companion: the benchmark's raw-results file with the
  flight's records (:mod:`pvtpp.records.flightlog`: :class:`~pvtpp.records.flightlog.FlightRecord`
  per processed frame, :class:`~pvtpp.records.flightlog.Forecast` for the forecasts made between
  results), read here by :func:`read_flight`.

Both are read by the one JSON-lines reader (:func:`pvtpp.records.jsonl.scan_jsonl`). A truncated
last line (a writer killed mid-record) is reported through ``problems`` instead of dropped
silently; anything else bad raises :class:`~pvtpp.records.raw.RawFormatError` naming file and line.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from pvtpp.records import flightlog
from pvtpp.records.flightlog import FlightLog, FlightRecord, Forecast, num_or_none
from pvtpp.records.jsonl import JsonlFile, scan_jsonl
from pvtpp.records.raw import RawFormatError
from pvtpp.types import Box

__all__ = [
    "CAMERA",
    "FLIGHT_LOG",
    "GROUND_TRUTH",
    "SUMMARY",
    "CameraPinhole",
    "FrameTruth",
    "TruthWriter",
    "read_camera",
    "read_flight",
    "read_truth",
    "read_truth_lines",
]

# the files of a mission's run folder
SUMMARY = "summary.json"
FLIGHT_LOG = "flight_log.jsonl"
GROUND_TRUTH = "ground_truth.jsonl"
#: the camera's pinhole intrinsics (``width_px`` … ``cy_px``), written beside a training flight by
#: ``benchmarks/flight_training_set.py`` (the ground truth does not record them)
CAMERA = "camera.json"


def _box_or_none(value: Any) -> Box | None:
    if value is None:
        return None
    if isinstance(value, Box):
        return value if value.is_valid() else None
    if isinstance(value, Mapping):
        value = [value.get(k) for k in ("x_px", "y_px", "w_px", "h_px")]
    vals = [float("nan") if v is None else float(v) for v in value]
    if len(vals) != 4:
        raise ValueError(f"a box needs 4 numbers [x, y, w, h], got {value!r}")
    box = Box.from_xywh(vals)
    return box if box.is_valid() else None


def _nums(vals: Any) -> list[float | None] | None:
    return None if vals is None else [num_or_none(float(v)) for v in vals]


def _floats(value: Any, n: int) -> tuple[float, ...] | None:
    if value is None:
        return None
    vals = tuple(float("nan") if v is None else float(v) for v in value)
    if len(vals) != n:
        raise ValueError(f"expected {n} numbers, got {value!r}")
    return vals


@dataclass(frozen=True)
class FrameTruth:
    """Ground truth for one camera frame (simulation only)."""

    frame_index: int
    t_s: float
    box: Box | None  # None when the target is out of view
    visibility: str  # IN_VIEW | PARTIAL | OUT_OF_VIEW (companion.wire.Visibility names)
    visible_fraction: float
    target_ned_m: tuple[float, float, float]
    vehicle_ned_m: tuple[float, float, float] | None = None
    image_wh_px: tuple[int, int] | None = None
    #: in the camera's frame: seen, or hidden behind something with its centre inside the image
    #: (None: not known, a run recorded before it was)
    in_frame: bool | None = None

    @property
    def in_view(self) -> bool:
        return self.visibility != "OUT_OF_VIEW" and self.box is not None

    def to_json(self) -> dict[str, Any]:
        return {
            "frame_index": self.frame_index,
            "t_s": self.t_s,
            "box_xywh": None if self.box is None else _nums(self.box.to_xywh()),
            "visibility": self.visibility,
            "visible_fraction": num_or_none(self.visible_fraction),
            "target_ned_m": _nums(self.target_ned_m),
            "vehicle_ned_m": _nums(self.vehicle_ned_m),
            "image_wh_px": None if self.image_wh_px is None else list(self.image_wh_px),
            **({} if self.in_frame is None else {"in_frame": self.in_frame}),
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> FrameTruth:
        wh = d.get("image_wh_px")
        return cls(
            frame_index=int(d["frame_index"]),
            t_s=float(d["t_s"]),
            box=_box_or_none(d.get("box_xywh")),
            visibility=str(d["visibility"]),
            visible_fraction=float(
                d.get("visible_fraction") if d.get("visible_fraction") is not None else 0.0
            ),
            target_ned_m=_floats(d["target_ned_m"], 3),  # type: ignore[arg-type]
            vehicle_ned_m=_floats(d.get("vehicle_ned_m"), 3),  # type: ignore[arg-type]
            image_wh_px=None if wh is None else (int(wh[0]), int(wh[1])),
            in_frame=None if d.get("in_frame") is None else bool(d["in_frame"]),
        )


def _note_truncated(f: JsonlFile | FlightLog, problems: list[str]) -> None:
    cut = f.truncated if isinstance(f, JsonlFile) else f.truncated_line
    if cut is not None:
        problems.append(f"{f.path}:{cut[0]}: truncated last record ignored ({cut[1]} bytes)")


def read_flight(
    path: str | Path, problems: list[str] | None = None
) -> tuple[list[FlightRecord], list[Forecast]]:
    """A flight log's frame records and its standalone forecasts (``prediction`` lines, made
    between results), read by :func:`pvtpp.records.flightlog.read_flight_log`.

    ``problems`` collects recoverable issues (a truncated last line) for the report.
    """
    flight = flightlog.read_flight_log(path)
    _note_truncated(flight, [] if problems is None else problems)
    return flight.records, flight.forecasts


def read_truth(path: str | Path, problems: list[str] | None = None) -> list[FrameTruth]:
    return [t for _, t in read_truth_lines(path, problems)]


def read_truth_lines(path: str | Path, problems: list[str] | None = None) -> list[tuple[int, FrameTruth]]:
    """Each ground-truth record with its line number (for errors that name the line)."""
    f = scan_jsonl(path, require_header=False)
    _note_truncated(f, [] if problems is None else problems)
    out = []
    for i, obj in f.lines:
        try:
            out.append((i, FrameTruth.from_json(obj)))
        except (KeyError, TypeError, ValueError) as exc:
            raise RawFormatError(f"{f.path}:{i}: bad ground-truth record: {exc!s}") from exc
    return out


@dataclass(frozen=True)
class CameraPinhole:
    """A run's camera intrinsics (``camera.json``): focal lengths and principal point, pixels."""

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float


def read_camera(path: str | Path) -> CameraPinhole:
    """A run folder's ``camera.json``; a missing file, a missing or unknown field, a focal length
    that is not positive or a value that is not finite raise :class:`RawFormatError` naming the file."""
    path = Path(path)
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RawFormatError(
            f"{path}: no camera intrinsics (written by benchmarks/flight_training_set.py)"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RawFormatError(f"{path}: not a JSON object: {exc}") from None
    names = list(CameraPinhole.__dataclass_fields__)
    if not isinstance(d, dict) or set(d) != set(names):
        got = sorted(d) if isinstance(d, dict) else type(d).__name__
        raise RawFormatError(f"{path}: expected the fields {', '.join(names)}, got {got}")
    try:
        cam = CameraPinhole(*(float(d[k]) for k in names))
    except (TypeError, ValueError) as exc:
        raise RawFormatError(f"{path}: {exc}") from None
    if not all(math.isfinite(v) for v in (cam.cx_px, cam.cy_px)) or not (
        0 < cam.fx_px < math.inf and 0 < cam.fy_px < math.inf
    ):
        raise RawFormatError(f"{path}: focal lengths must be finite and > 0, the principal point finite")
    return cam


class TruthWriter:
    """Append-only ``ground_truth.jsonl`` writer, flushed per record."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: IO[str] = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()
        self.count = 0

    def write(self, truth: FrameTruth) -> None:
        self._f.write(json.dumps(truth.to_json(), allow_nan=False) + "\n")
        self._f.flush()
        self.count += 1

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> TruthWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
