"""What a mission records and how it reads it back.

Two line-oriented files per run, JSON objects one per line, flushed per record:

* ``ground_truth.jsonl`` — written by the runner from the simulator's zenoh streams, one
  :class:`FrameTruth` per camera frame: the target's ground-truth box and visibility, the target's
  and the vehicle's NED positions at the frame's exposure time.
* ``flight_log.jsonl`` — written by the companion, one :class:`LogRecord` per processed frame
  (the benchmark's raw-result schema: frame index, start/done times, raw box, score, forecasts),
  plus standalone forecast lines (:class:`LogPrediction`, :func:`read_forecasts`) made between
  results.

Readers report a truncated last line (a writer killed mid-record) through ``problems`` instead of
dropping it silently, and raise :class:`RecordError` naming file and line for anything else.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from pvtpp.types import Box

__all__ = [
    "FrameTruth",
    "LogPrediction",
    "LogRecord",
    "RecordError",
    "TruthWriter",
    "read_flight",
    "read_flight_log",
    "read_forecasts",
    "read_truth",
]


class RecordError(ValueError):
    """A record file that cannot be read; the message names the file, the line and the field."""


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


def _num(v: float) -> float | None:
    """A finite float for JSON, None for NaN / inf (JSON has no NaN)."""
    return float(v) if math.isfinite(v) else None


def _nums(vals: Any) -> list[float | None] | None:
    return None if vals is None else [_num(float(v)) for v in vals]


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

    @property
    def in_view(self) -> bool:
        return self.visibility != "OUT_OF_VIEW" and self.box is not None

    def to_json(self) -> dict[str, Any]:
        return {
            "frame_index": self.frame_index,
            "t_s": self.t_s,
            "box_xywh": None if self.box is None else _nums(self.box.to_xywh()),
            "visibility": self.visibility,
            "visible_fraction": _num(self.visible_fraction),
            "target_ned_m": _nums(self.target_ned_m),
            "vehicle_ned_m": _nums(self.vehicle_ned_m),
            "image_wh_px": None if self.image_wh_px is None else list(self.image_wh_px),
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
        )


@dataclass(frozen=True)
class LogPrediction:
    target_frame: float
    box: Box | None
    t_made_s: float


@dataclass(frozen=True)
class LogRecord:
    """One processed frame of the companion's flight log (the raw-result schema)."""

    frame_index: int
    t_start_s: float
    t_done_s: float
    box: Box | None
    score: float
    predictions: tuple[LogPrediction, ...] = ()
    predictor_latency_s: float = 0.0
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def latency_s(self) -> float:
        """Tracker + predictor time for this frame (``t_done_s`` includes the predictor's cost)."""
        return self.t_done_s - self.t_start_s


# field names accepted in a flight-log line (the raw-result schema, plus aliases older writers used)
_BOX_KEYS = ("box_xywh", "box", "raw_box_xywh")
_PRED_KEYS = ("predictions", "forecasts")


def _first(d: Mapping[str, Any], keys: tuple[str, ...]) -> Any:
    for k in keys:
        if k in d:
            return d[k]
    return None


def _parse_prediction(p: Mapping[str, Any]) -> LogPrediction:
    return LogPrediction(
        target_frame=float(p["target_frame"]),
        box=_box_or_none(_first(p, _BOX_KEYS)),
        t_made_s=float(p.get("t_made_s", math.nan)),
    )


def parse_log_record(d: Mapping[str, Any]) -> LogRecord:
    preds = _first(d, _PRED_KEYS) or []
    if isinstance(preds, Mapping):
        preds = [preds]
    preds = list(preds)
    if not preds and d.get("pred_frame") is not None and d.get("pred_box_xywh") is not None:
        # older companion logs: one forecast, the box the controller used, for frame pred_frame
        preds.append(
            {"target_frame": d["pred_frame"], "box_xywh": d["pred_box_xywh"], "t_made_s": d.get("t_done_s")}
        )
    known = {
        "frame_index",
        "t_start_s",
        "t_done_s",
        "score",
        "predictor_latency_s",
        "pred_frame",
        "pred_box_xywh",
        *_BOX_KEYS,
        *_PRED_KEYS,
    }
    return LogRecord(
        frame_index=int(d["frame_index"]),
        t_start_s=float(d["t_start_s"]),
        t_done_s=float(d["t_done_s"]),
        box=_box_or_none(_first(d, _BOX_KEYS)),
        score=float(d.get("score", math.nan) if d.get("score") is not None else math.nan),
        predictions=tuple(_parse_prediction(p) for p in preds),
        predictor_latency_s=float(d.get("predictor_latency_s") or 0.0),
        extra={k: v for k, v in d.items() if k not in known},
    )


def _iter_json_lines(path: Path, problems: list[str]) -> Iterator[tuple[int, dict[str, Any]]]:
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise RecordError(f"{path}: cannot read: {exc.strerror}") from exc
    lines = text.split("\n")
    ends_clean = text.endswith("\n") or not text
    for i, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        last = i == len(lines) or (i == len(lines) - 1 and not lines[-1])
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            if last and not ends_clean:
                problems.append(f"{path}:{i}: truncated last record ignored ({len(line)} bytes)")
                return
            raise RecordError(f"{path}:{i}: not a JSON record: {exc.msg}") from exc
        if not isinstance(obj, dict):
            raise RecordError(f"{path}:{i}: expected a JSON object, got {type(obj).__name__}")
        yield i, obj


def read_flight(
    path: str | Path, problems: list[str] | None = None
) -> tuple[list[LogRecord], list[LogPrediction]]:
    """One pass over a flight log: its frame records and its standalone forecasts (rawio
    ``prediction`` lines, made between results); header and event lines are skipped.

    ``problems`` collects recoverable issues (a truncated last line) for the report.
    """
    path = Path(path)
    problems = [] if problems is None else problems
    records: list[LogRecord] = []
    forecasts: list[LogPrediction] = []
    for i, obj in _iter_json_lines(path, problems):
        if obj.get("type") == "prediction":
            parse, out, what = _parse_prediction, forecasts, "forecast line"
        elif "frame_index" in obj and "t_done_s" in obj:
            parse, out, what = parse_log_record, records, "flight-log record"
        else:
            continue  # header / event lines
        try:
            out.append(parse(obj))
        except (KeyError, TypeError, ValueError) as exc:
            raise RecordError(f"{path}:{i}: bad {what}: {exc!s}") from exc
    return records, forecasts


def read_flight_log(path: str | Path, problems: list[str] | None = None) -> list[LogRecord]:
    """All frame records of a flight log (see :func:`read_flight`)."""
    return read_flight(path, problems)[0]


def read_forecasts(path: str | Path, problems: list[str] | None = None) -> list[LogPrediction]:
    """The flight log's standalone forecasts (see :func:`read_flight`)."""
    return read_flight(path, problems)[1]


def read_truth(path: str | Path, problems: list[str] | None = None) -> list[FrameTruth]:
    path = Path(path)
    problems = [] if problems is None else problems
    out = []
    for i, obj in _iter_json_lines(path, problems):
        try:
            out.append(FrameTruth.from_json(obj))
        except (KeyError, TypeError, ValueError) as exc:
            raise RecordError(f"{path}:{i}: bad ground-truth record: {exc!s}") from exc
    return out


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
