"""The record types of a raw-results file and of a flight log, and the one reader for both.

A flight log is a raw-results file (:mod:`pvtpp.records.jsonl`, schema ``pvtpp.raw``) whose
``result`` records carry the flight's own fields too, so ``pvtpp bench eval`` scores a flight, a
mission summarises it and the replay source re-runs it, all through :func:`read_flight_log`:

* ``result``: a processed frame with a finite box: ``frame_index``, ``t_start_s``, ``t_done_s``,
  ``box_xywh``, ``score`` and ``predictions`` (forecasts ``target_frame``, ``box_xywh``,
  ``t_made_s``), plus, from a flight, the fields of :class:`FlightRecord`;
* ``flight_frame``: a processed frame without a box (NaN, tracker error), ``box_xywh: null``;
* ``prediction``: a forecast made between results (``based_on_frame`` added), a :class:`Forecast`;
* any other type is kept as it is (:attr:`FlightLog.other_records`).

Flight fields: ``t_capture_s``, ``status`` (ACTIVE / COASTING / LOST / IDLE), ``valid`` and
``reason``, ``pred_frame`` / ``pred_box_xywh`` (the controller's box for the newest frame when the
result became available), ``commands`` (everything sent since the previous record), ``vehicle``
and ``gimbal`` state, ``gt_xywh`` / ``gt_pred_xywh`` and ``cle_px`` / ``cle_pred_px`` when ground
truth is known, ``predictor_latency_s`` and ``clock_offset_s`` (companion clock minus world time).
Times are world seconds (frame ``f`` at ``f / fps``).

Older flight logs still read: no header line, records without ``type``, the field aliases
``box`` / ``raw_box_xywh`` (for ``box_xywh``) and ``forecasts`` (for ``predictions``); their
unknown fields are kept in :attr:`FlightRecord.extra`. In a typed record an unknown field is an error.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pvtpp.records.jsonl import SCHEMA, RecordWriter, field_of, scan_jsonl
from pvtpp.records.raw import RawFormatError, RawSequence
from pvtpp.types import Box

__all__ = [
    "FLIGHT_FORMAT",
    "FlightLog",
    "FlightLogWriter",
    "FlightRecord",
    "Forecast",
    "box_or_none",
    "cle_px",
    "num_or_none",
    "read_flight_log",
]

_NUM = (int, float)

FLIGHT_FORMAT = "pvtpp-flightlog/1"  # the flight fields on top of the raw results, in the header's meta


def box_or_none(box: Box | None) -> list[float] | None:
    """A box as the log's ``[x, y, w, h]``, None when missing or not finite."""
    if box is None or not box.is_finite():
        return None
    return [float(v) for v in box.to_xywh()]


def num_or_none(v: float | None) -> float | None:
    """A finite float for the log, None for a missing or non-finite value (JSON has no NaN)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def cle_px(a: Sequence[float] | None, b: Sequence[float] | None) -> float | None:
    """Centre distance of two xywh boxes, None if either is missing or not finite."""
    if a is None or b is None:
        return None
    if not all(math.isfinite(float(v)) for v in [*a, *b]):
        return None
    return Box.from_xywh(a).center_distance_px(Box.from_xywh(b))


def _usable(xywh: Sequence[float] | None) -> Box | None:
    """The box of ``xywh`` if it is finite with a positive size (what scoring can use), else None."""
    if xywh is None:
        return None
    box = Box.from_xywh(xywh)
    return box if box.is_valid() else None


@dataclass(frozen=True)
class Forecast:
    """A forecast: the box predicted for ``target_frame``, made at world time ``t_made_s``."""

    target_frame: float
    box_xywh: tuple[float, float, float, float] | None  # None: no box
    t_made_s: float  # NaN: not recorded (older logs; the result's t_done_s stands in)
    based_on_frame: int = -1

    @property
    def box(self) -> Box | None:
        return _usable(self.box_xywh)


@dataclass(frozen=True)
class FlightRecord:
    """One processed frame (a ``result`` or ``flight_frame`` record)."""

    frame_index: int
    t_capture_s: float
    t_start_s: float
    t_done_s: float
    box_xywh: list[float] | None  # raw tracker box (None when the tracker gave no finite box)
    score: float | None
    status: str  # tracking state after this frame: ACTIVE / COASTING / LOST / IDLE
    valid: bool = True
    reason: str = ""
    predictions: tuple[
        Forecast, ...
    ] = ()  # made when this result became available (based_on_frame: this one)
    predictor_latency_s: float = 0.0
    pred_frame: float | None = None  # frame index the controller's box is for
    pred_box_xywh: list[float] | None = None
    pred_source: str | None = None
    # an older log's commands sent since the previous record (new logs write ``command`` records)
    commands: list[dict[str, Any]] = field(default_factory=list)
    vehicle: dict[str, Any] = field(default_factory=dict)
    gimbal: dict[str, Any] = field(default_factory=dict)
    gt_xywh: list[float] | None = None  # ground truth of frame_index (simulation)
    gt_pred_xywh: list[float] | None = None  # ground truth of pred_frame
    cle_px: float | None = None
    cle_pred_px: float | None = None
    clock_offset_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)  # unknown fields of an older log's line

    def to_json(self) -> str:
        kind = "result" if self.box_xywh is not None else "flight_frame"
        d = {"type": kind, **asdict(self)}
        d["predictions"] = [_forecast_json(p) for p in self.predictions]
        if not d["commands"]:
            del d["commands"]  # only older logs carry commands inside their frame records
        d.update(d.pop("extra"))
        if d["score"] is None:
            d["score"] = 0.0
        return json.dumps(d, allow_nan=False, separators=(",", ":"))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str) -> FlightRecord:
        """A record from its JSON object, types checked; ``where`` (``FILE:LINE``) names it in errors."""
        rec = dict(d)
        kind = rec.pop("type", None)
        if kind is None:
            rec = _from_older_writer(rec)
        # a benchmark's result has no flight fields: captured when started, no tracking state
        rec.setdefault("t_capture_s", rec.get("t_start_s"))
        rec.setdefault("status", "")
        field_of(rec, "frame_index", int, where)
        for name in ("t_capture_s", "t_start_s", "t_done_s"):
            field_of(rec, name, _NUM, where)
        older = kind is None
        rec["box_xywh"] = _box_field(rec, "box_xywh", where, kind != "result", older)
        for name in ("pred_box_xywh", "gt_xywh", "gt_pred_xywh"):
            rec[name] = _box_field(rec, name, where, True, older)
        if kind == "result" or rec.get("score") is not None:
            field_of(rec, "score", _NUM, where)
        preds = rec.get("predictions") or []
        if not isinstance(preds, list):
            raise RawFormatError(f"{where}: predictions must be a list")
        rec["predictions"] = tuple(_forecast(p, where, older, rec["frame_index"]) for p in preds)
        names = set(cls.__dataclass_fields__) - {"extra"}
        unknown = [k for k in rec if k not in names]
        if unknown and older:  # an older writer's field: kept, not interpreted
            rec = {**{k: v for k, v in rec.items() if k in names}, "extra": {k: rec[k] for k in unknown}}
        elif unknown:
            raise RawFormatError(f"{where}: unknown field {unknown[0]!r}")
        try:
            return cls(**rec)
        except TypeError as exc:
            raise RawFormatError(f"{where}: {exc}") from None

    @property
    def box(self) -> Box | None:
        """The tracker's box, None when it gave none (or one without a positive size)."""
        return _usable(self.box_xywh)

    @property
    def pred_box(self) -> Box | None:
        return _usable(self.pred_box_xywh)

    @property
    def latency_s(self) -> float:
        """Tracker + predictor time for this frame (``t_done_s`` includes the predictor's cost)."""
        return self.t_done_s - self.t_start_s

    @property
    def forecasts(self) -> tuple[Forecast, ...]:
        """The forecasts made when this result became available."""
        return self.predictions


# field names older writers used, and what they are now
_ALIASES = {"box": "box_xywh", "raw_box_xywh": "box_xywh", "forecasts": "predictions"}
_BOX_DICT_KEYS = ("x_px", "y_px", "w_px", "h_px")


def _from_older_writer(d: dict[str, Any]) -> dict[str, Any]:
    """A record written without ``type`` (older flight logs): aliases renamed, defaults filled."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.setdefault(_ALIASES.get(k, k), v)
    box = out.get("box_xywh")
    if isinstance(box, Mapping):
        out["box_xywh"] = [box.get(k) for k in _BOX_DICT_KEYS]
    preds = out.get("predictions")
    if isinstance(preds, Mapping):
        preds = [preds]
    out["predictions"] = [
        {
            "target_frame": p.get("target_frame"),
            "box_xywh": next((p[k] for k in ("box_xywh", "box", "raw_box_xywh") if k in p), None),
            "t_made_s": p.get("t_made_s", math.nan),
        }
        if isinstance(p, Mapping)
        else p
        for p in preds or []
    ]
    out.setdefault("box_xywh", None)
    out.setdefault("score", None)
    return out


def _box_field(
    rec: Mapping[str, Any], key: str, where: str, nullable: bool, older: bool = False
) -> list[float] | None:
    """``rec[key]`` as 4 floats (or None where ``nullable``); an older writer's box with a null
    value in it is None (no usable box)."""
    b = rec.get(key) if nullable else field_of(rec, key, list, where)
    if b is None:
        return None
    if not isinstance(b, list):
        raise RawFormatError(f"{where}: field {key!r} has the wrong type ({b!r})")
    ok = [(v is None and older) or (isinstance(v, _NUM) and not isinstance(v, bool)) for v in b]
    if len(b) != 4 or not all(ok):
        raise RawFormatError(f"{where}: {key} must be 4 numbers, got {b!r}")
    if any(v is None for v in b):
        return None
    return [float(v) for v in b]


def _forecast_entry(p: Any, where: str, older: bool = False) -> dict[str, Any]:
    if not isinstance(p, Mapping):
        raise RawFormatError(f"{where}: predictions must be objects")
    return {
        "target_frame": _frame_number(p, "target_frame", where),
        "box_xywh": _box_field(p, "box_xywh", where, older, older),
        "t_made_s": float(field_of(p, "t_made_s", _NUM, where)),
    }


def _forecast(p: Any, where: str, older: bool, frame_index: int) -> Forecast:
    e = _forecast_entry(p, where, older)
    box = e["box_xywh"]
    return Forecast(float(e["target_frame"]), None if box is None else tuple(box), e["t_made_s"], frame_index)


def _forecast_json(p: Forecast) -> dict[str, Any]:
    """A result's forecast as written: ``based_on_frame`` is the result's own frame, not repeated."""
    box = None if p.box_xywh is None else list(p.box_xywh)
    return {"target_frame": int(p.target_frame), "box_xywh": box, "t_made_s": p.t_made_s}


def _frame_number(rec: Mapping[str, Any], key: str, where: str) -> int:
    v = field_of(rec, key, _NUM, where)
    if isinstance(v, float) and not (math.isfinite(v) and v == round(v)):
        raise RawFormatError(f"{where}: field {key!r} is not a frame index ({v!r})")
    return int(v)


def _standalone(d: Mapping[str, Any], where: str) -> Forecast:
    return _forecast(d, where, False, _frame_number(d, "based_on_frame", where))


@dataclass(frozen=True)
class FlightLog:
    """A flight log or raw-results file, read."""

    path: Path
    header: dict[str, Any]  # {} for an older log without a header line
    records: list[FlightRecord]  # result and flight_frame records, in file order
    forecasts: list[Forecast]  # standalone prediction records, in file order
    truncated_tail: bool  # the last line was partial (the writer was killed mid-line) and dropped
    truncated_line: tuple[int, int] | None = None  # (line number, bytes) of that partial line
    other_records: tuple[dict[str, Any], ...] = ()  # records of other types
    all_forecasts: tuple[Forecast, ...] = ()  # those of the results and the standalone ones, in file order

    def to_raw(self) -> RawSequence:
        """The benchmark's view: the results with a box and every forecast, in file order;
        ``flight_frame`` records (no box) join the other records."""
        results = [r for r in self.records if r.box_xywh is not None]
        h = self.header
        if not h:
            raise RawFormatError(f"{self.path}: no {SCHEMA!r} header: an older flight log, not raw results")
        if not results:
            raise RawFormatError(f"{self.path}: video {h.get('video')!r}: no result records")
        fc = self.all_forecasts
        no_box = tuple(json.loads(r.to_json()) for r in self.records if r.box_xywh is None)
        return RawSequence(
            video=h["video"],
            tracker=h["tracker"],
            fps=float(h["fps"]),
            frame_index=np.array([r.frame_index for r in results], np.int64),
            t_start_s=np.array([r.t_start_s for r in results]),
            t_done_s=np.array([r.t_done_s for r in results]),
            boxes_xywh=np.array([r.box_xywh for r in results]),
            scores=np.array([r.score for r in results]),
            forecast_target=np.array([int(f.target_frame) for f in fc], np.int64),
            forecast_boxes_xywh=np.array([f.box_xywh for f in fc]).reshape(-1, 4),
            forecast_t_made_s=np.array([f.t_made_s for f in fc]),
            forecast_based_on=np.array([f.based_on_frame for f in fc], np.int64),
            source=str(self.path),
            truncated_tail=self.truncated_tail,
            other_records=no_box + self.other_records,
            meta=dict(h.get("meta") or {}),
        )


def read_flight_log(
    path: str | Path, require_header: bool = False, allow_truncated: bool = True
) -> FlightLog:
    """Read a flight log or raw-results file (the one reader; see the module docstring).

    A partial last line is dropped and reported (:attr:`FlightLog.truncated_tail`, a log warning)
    unless ``allow_truncated`` is False; anything else bad raises :class:`RawFormatError` naming
    the file and the line. ``require_header`` refuses older logs without a header line.
    """
    f = scan_jsonl(path, require_header, allow_truncated)
    records: list[FlightRecord] = []
    standalone: list[Forecast] = []
    every: list[Forecast] = []
    others: list[dict[str, Any]] = []
    for n, d in f.lines:
        where = f"{f.path}:{n}"
        kind = d.get("type")
        if kind in ("result", "flight_frame") or (kind is None and "frame_index" in d and "t_done_s" in d):
            rec = FlightRecord.from_dict(d, where)
            records.append(rec)
            every.extend(rec.forecasts)
        elif kind == "prediction":
            p = _standalone(d, where)
            standalone.append(p)
            every.append(p)
        elif isinstance(kind, str) or kind is None:
            others.append(d)
        else:
            raise RawFormatError(f"{where}: field 'type' has the wrong type ({kind!r})")
    return FlightLog(
        path=f.path,
        header=dict(f.header or {}),
        records=records,
        forecasts=standalone,
        truncated_tail=f.truncated_tail,
        truncated_line=f.truncated,
        other_records=tuple(others),
        all_forecasts=tuple(every),
    )


class FlightLogWriter(RecordWriter):
    """The record writer opened for a flight: appends to an existing log (its header stays the
    first line), marks the header's meta with :data:`FLIGHT_FORMAT`; :meth:`write` takes a
    :class:`FlightRecord`, :meth:`write_prediction` a forecast made between results."""

    def __init__(
        self,
        path: str | Path,
        meta: Mapping[str, Any] | None = None,
        *,
        video: str = "flight",
        tracker: str = "",
        fps: float = 30.0,
        fsync: bool = False,
    ) -> None:
        super().__init__(
            path, video, tracker, fps, {"format": FLIGHT_FORMAT, **dict(meta or {})}, append=True, fsync=fsync
        )
