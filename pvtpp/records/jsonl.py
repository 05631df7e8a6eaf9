"""The JSON-lines record format (schema ``pvtpp.raw``): one line reader and one writer.

A file is one JSON object per line, written and flushed one record at a time:

* first line, the header: ``{"type": "header", "schema": "pvtpp.raw", "version": 1, "video": ...,
  "tracker": ..., "fps": 30.0, "meta": {...}}``;
* then records, each with a ``type``: ``result`` (a processed frame), ``prediction`` (a forecast
  made outside a result), a flight log's ``flight_frame``, or any other type (kept, not scored).
  What the record types hold is :mod:`pvtpp.records.flightlog`'s business; this module only
  moves lines.

A crash-killed writer can leave a truncated last line (no final newline, not JSON): the reader
reports it (:attr:`JsonlFile.truncated`) or, with ``allow_truncated=False``, raises. Any other bad
line raises :class:`RawFormatError` naming the file and the line as ``FILE:LINE: ...``. Missing
values are JSON ``null``; NaN is never written.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

from pvtpp.fieldchecks import positive
from pvtpp.records.raw import RawFormatError
from pvtpp.types import Prediction, TrackResult

__all__ = [
    "SCHEMA",
    "SCHEMA_VERSION",
    "FlightLine",
    "JsonlFile",
    "RecordWriter",
    "dumps",
    "field_of",
    "forecast_entry",
    "prediction_line",
    "result_line",
    "scan_jsonl",
]

log = logging.getLogger(__name__)

SCHEMA = "pvtpp.raw"
SCHEMA_VERSION = 1


class FlightLine(Protocol):
    """A record that writes its own line (:class:`~pvtpp.records.flightlog.FlightRecord`)."""

    def to_json(self) -> str: ...


def dumps(obj: Mapping[str, Any]) -> str:
    """One record as its line (without the newline): compact, no NaN."""
    return json.dumps(obj, allow_nan=False, separators=(",", ":"))


# ----------------------------------------------------------------------------------------------
# Reading
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class JsonlFile:
    """The records of a JSON-lines file, before any interpretation."""

    path: Path
    header: Mapping[str, Any] | None  # None: the file has no header line (older flight logs)
    lines: tuple[tuple[int, dict[str, Any]], ...]  # (line number, record) after the header
    truncated: tuple[int, int] | None = None  # (line number, bytes) of a dropped partial last line

    @property
    def truncated_tail(self) -> bool:
        return self.truncated is not None


def field_of(rec: Mapping[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    """``rec[key]``, checked to be of ``kind`` (a bool is never a number)."""
    if key not in rec:
        raise RawFormatError(f"{where}: missing field {key!r}")
    v = rec[key]
    if isinstance(v, bool) or not isinstance(v, kind):
        raise RawFormatError(f"{where}: field {key!r} has the wrong type ({v!r})")
    return v


def _check_header(rec: Mapping[str, Any], where: str) -> None:
    if rec.get("schema") != SCHEMA:
        raise RawFormatError(f"{where}: expected a {SCHEMA!r} header record first")
    if rec.get("version") != SCHEMA_VERSION:
        raise RawFormatError(f"{where}: unsupported schema version {rec.get('version')!r}")
    field_of(rec, "video", str, where)
    field_of(rec, "tracker", str, where)
    fps = field_of(rec, "fps", (int, float), where)
    positive(f"{where}: fps", fps, error=RawFormatError)


def scan_jsonl(path: str | Path, require_header: bool = True, allow_truncated: bool = True) -> JsonlFile:
    """Read every line of ``path`` as a JSON object (the one line reader of the project).

    With ``require_header`` the first line must be a ``pvtpp.raw`` header; otherwise a file
    without one (older flight logs, ground-truth files) reads with ``header=None``. A header,
    when present, is checked either way.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RawFormatError(f"{path}: cannot read: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise RawFormatError(f"{path}: not UTF-8 text ({exc})") from exc
    rows = text.split("\n")
    complete_last = text.endswith("\n") or not text
    if complete_last:
        rows.pop()
    header: Mapping[str, Any] | None = None
    lines: list[tuple[int, dict[str, Any]]] = []
    truncated: tuple[int, int] | None = None
    for n, line in enumerate(rows, start=1):
        where = f"{path}:{n}"
        if not line.strip():
            raise RawFormatError(f"{where}: empty line")
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            if n == len(rows) and not complete_last and (header is not None or not require_header):
                if not allow_truncated:
                    raise RawFormatError(f"{where}: truncated last record (writer killed?)") from exc
                log.warning("%s: truncated last record ignored (writer killed mid-line?)", where)
                truncated = (n, len(line))
                break
            raise RawFormatError(f"{where}: not valid JSON: {exc.msg}") from exc
        if not isinstance(rec, dict):
            raise RawFormatError(f"{where}: a record must be a JSON object, got {type(rec).__name__}")
        if rec.get("type") == "header":
            if n != 1:
                raise RawFormatError(f"{where}: a second header")
            _check_header(rec, where)
            header = rec
            continue
        if n == 1 and require_header:
            raise RawFormatError(f"{where}: expected a {SCHEMA!r} header record first")
        lines.append((n, rec))
    if require_header and header is None:
        raise RawFormatError(f"{path}: empty file (no header)")
    return JsonlFile(path, header, tuple(lines), truncated)


# ----------------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------------
def _target_int(t: float, where: Path) -> int:
    if not math.isfinite(t) or t != round(t):
        raise RawFormatError(f"{where}: forecast target frame {t!r} is not a whole frame index")
    return round(t)


def result_line(
    frame_index: int,
    t_start_s: float,
    t_done_s: float,
    box_xywh: Sequence[float],
    score: float,
    predictions: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """A ``result`` record (``predictions``: forecasts as :func:`forecast_entry` dicts)."""
    rec: dict[str, Any] = {
        "type": "result",
        "frame_index": int(frame_index),
        "t_start_s": float(t_start_s),
        "t_done_s": float(t_done_s),
        "box_xywh": [float(v) for v in box_xywh],
        "score": float(score),
    }
    if predictions:
        rec["predictions"] = list(predictions)
    return rec


def forecast_entry(target_frame: int, box_xywh: Sequence[float], t_made_s: float) -> dict[str, Any]:
    """A forecast inside a ``result`` record."""
    return {
        "target_frame": int(target_frame),
        "box_xywh": [float(v) for v in box_xywh],
        "t_made_s": float(t_made_s),
    }


def prediction_line(
    target_frame: int, box_xywh: Sequence[float], t_made_s: float, based_on_frame: int
) -> dict[str, Any]:
    """A standalone ``prediction`` record (a forecast made outside a result)."""
    return {
        "type": "prediction",
        **forecast_entry(target_frame, box_xywh, t_made_s),
        "based_on_frame": int(based_on_frame),
    }


class RecordWriter:
    """Writes one JSON-lines file, one flushed line per record (crash-safe up to a line).

    ``append=True`` appends to an existing non-empty file (its header stays the first line);
    otherwise the file is started afresh with a header. ``fsync`` syncs every line to disk.
    Use as a context manager.
    """

    def __init__(
        self,
        path: str | Path,
        video: str,
        tracker: str,
        fps: float,
        meta: Mapping[str, Any] | None = None,
        *,
        append: bool = False,
        fsync: bool = False,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        new = not append or not self.path.exists() or self.path.stat().st_size == 0
        self._f: IO[str] | None = open(self.path, "a" if append else "w", encoding="utf-8")  # noqa: SIM115
        self._fsync = fsync
        self.n_results = 0
        self.n_records = 0
        self.n_predictions = 0
        if new:
            header = {
                "type": "header",
                "schema": SCHEMA,
                "version": SCHEMA_VERSION,
                "video": video,
                "tracker": tracker,
                "fps": float(fps),
                "meta": dict(meta or {}),
            }
            self.write_line(header)

    def write_line(self, obj: Mapping[str, Any]) -> None:
        """Any record, as it is."""
        self.write_text(dumps(obj))

    def write_text(self, text: str) -> None:
        """One already serialised record."""
        if self._f is None:
            raise ValueError(f"{self.path}: writer is closed")
        self._f.write(text + "\n")
        self._f.flush()
        if self._fsync:
            os.fsync(self._f.fileno())

    def write_result(self, result: TrackResult, predictions: Sequence[Prediction] = ()) -> None:
        """A ``result`` record: a tracker output and the forecasts made from it."""
        preds = [
            forecast_entry(_target_int(p.target_frame, self.path), p.box.to_xywh(), p.t_made_s)
            for p in predictions
        ]
        self.write_line(
            result_line(
                result.frame_index,
                result.t_start_s,
                result.t_done_s,
                result.box.to_xywh(),
                result.score,
                preds,
            )
        )
        self.n_results += 1

    def write_prediction(
        self, target_frame: int, box_xywh: Sequence[float], t_made_s: float, based_on_frame: int
    ) -> None:
        """A standalone ``prediction`` record made live (box to 1e-6 px, time to 1 ns); a box or
        time that is not finite is a ValueError."""
        vals = [float(v) for v in box_xywh]
        if len(vals) != 4 or not all(math.isfinite(v) for v in vals) or not math.isfinite(t_made_s):
            raise ValueError(
                f"forecast for frame {target_frame}: box {box_xywh!r} / t_made_s {t_made_s!r} not finite"
            )
        self.write_line(
            prediction_line(
                target_frame, [round(v, 6) for v in vals], round(float(t_made_s), 9), based_on_frame
            )
        )
        self.n_predictions += 1

    def write(self, record: FlightLine) -> None:
        """A flight record (:class:`~pvtpp.records.flightlog.FlightRecord`: it serialises itself)."""
        self.write_text(record.to_json())
        self.n_records += 1

    def write_record(self, type: str, payload: Mapping[str, Any]) -> None:
        """A record of another type (a flight log's telemetry, an event)."""
        if type in ("header", "result", "prediction"):
            raise ValueError(f"use the dedicated method for {type!r} records")
        self.write_line({"type": type, **payload})

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> RecordWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
