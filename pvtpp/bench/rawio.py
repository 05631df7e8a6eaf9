"""Raw tracking results: the project's JSON-lines format and the official e-LAE/PVT++ pickles.

A :class:`RawSequence` is one tracker's output on one video: every processed frame with its world
times (``t_start_s``, ``t_done_s``; frame ``f`` is shown at ``f / fps``), box and score, plus the
forecasts a predictor made (target frame, box, time made). It is what the online runner writes,
what the companion's flight log records, and what ``pvtpp bench eval`` scores.

JSON lines (``<video>.jsonl``), one JSON object per line, written and flushed one record at a time:

* first line, the header: ``{"type": "header", "schema": "pvtpp.raw", "version": 1, "video": ...,
  "tracker": ..., "fps": 30.0, "meta": {...}}``;
* one ``{"type": "result", "frame_index": 12, "t_start_s": 0.4, "t_done_s": 0.445,
  "box_xywh": [x, y, w, h], "score": 0.9, "predictions": [{"target_frame": 14,
  "box_xywh": [...], "t_made_s": 0.45}]}`` per processed frame (``predictions`` optional);
* optionally ``{"type": "prediction", "target_frame": ..., "box_xywh": ..., "t_made_s": ...,
  "based_on_frame": ...}`` for forecasts made outside a result record;
* any other ``type`` (a flight log's telemetry, say) is kept in :attr:`RawSequence.other_records`.

A crash-killed writer can leave a truncated last line; the reader reports it (log warning and
:attr:`RawSequence.truncated_tail`) or, with ``allow_truncated=False``, raises. A bad line anywhere
else raises :class:`RawFormatError` naming the file and the line.

Official pickles (``<tracker>/<video>.pkl``) are read with a restricted unpickler that admits only
plain containers, numbers, strings and numpy arrays/scalars.
"""

from __future__ import annotations

import io
import json
import logging
import math
import os
import pickle
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from pvtpp.types import Prediction, TrackResult

__all__ = [
    "SCHEMA",
    "SCHEMA_VERSION",
    "RawFormatError",
    "RawSequence",
    "RawWriter",
    "read_official_pickle",
    "read_raw",
    "read_raw_jsonl",
    "restricted_load",
    "write_official_pickle",
    "write_raw_jsonl",
]

log = logging.getLogger(__name__)

SCHEMA = "pvtpp.raw"
SCHEMA_VERSION = 1


class RawFormatError(ValueError):
    """A raw-result file that cannot be used; the message names the file, video and row."""


# ----------------------------------------------------------------------------------------------
# The in-memory record
# ----------------------------------------------------------------------------------------------
def _f64(a: Any, shape_tail: tuple[int, ...] = ()) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.size == 0:
        arr = arr.reshape((0, *shape_tail))
    return arr


@dataclass(frozen=True, eq=False)
class RawSequence:
    """One tracker's raw output on one video (arrays, one row per processed frame)."""

    video: str
    tracker: str
    fps: float
    frame_index: np.ndarray  # (M,) int64, strictly increasing
    t_start_s: np.ndarray  # (M,)
    t_done_s: np.ndarray  # (M,) the toolkit's ``timestamps``, non-decreasing
    boxes_xywh: np.ndarray  # (M, 4)
    scores: np.ndarray  # (M,)
    forecast_target: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (K,)
    forecast_boxes_xywh: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # (K, 4)
    forecast_t_made_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (K,)
    forecast_based_on: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (K,)
    source: str = ""
    truncated_tail: bool = False
    other_records: tuple[Mapping[str, Any], ...] = ()
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = f"{self.source or '<memory>'}: video {self.video!r}"
        fi = np.asarray(self.frame_index)
        if (fi.size and not np.issubdtype(fi.dtype, np.integer)) and (
            not np.all(np.isfinite(fi)) or not np.all(fi == np.round(fi))
        ):
            bad = int(np.flatnonzero(~np.isfinite(fi) | (fi != np.round(fi)))[0])
            raise RawFormatError(f"{where}: row {bad}: frame index {fi[bad].item()!r} is not an integer")
        fi = fi.astype(np.int64).reshape(-1)
        ts, td = _f64(self.t_start_s).reshape(-1), _f64(self.t_done_s).reshape(-1)
        boxes, scores = _f64(self.boxes_xywh, (4,)), _f64(self.scores).reshape(-1)
        m = fi.shape[0]
        if m == 0:
            raise RawFormatError(f"{where}: no results")
        for name, arr in (("t_start_s", ts), ("t_done_s", td), ("scores", scores)):
            if arr.shape != (m,):
                raise RawFormatError(f"{where}: {name} has {arr.shape[0]} rows, frame indices have {m}")
        if boxes.shape != (m, 4):
            raise RawFormatError(f"{where}: boxes have shape {boxes.shape}, expected ({m}, 4)")
        _check_boxes(boxes, where, "row")
        for name, arr in (("t_start_s", ts), ("t_done_s", td)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise RawFormatError(f"{where}: row {bad[0]}: {name} is {arr[bad[0]].item()!r}")
        if fi[0] < 0:
            raise RawFormatError(f"{where}: row 0: negative frame index {fi[0]}")
        back = np.flatnonzero(np.diff(fi) <= 0)
        if back.size:
            k = int(back[0]) + 1
            raise RawFormatError(
                f"{where}: row {k}: frame index {fi[k]} does not increase (previous {fi[k - 1]})"
            )
        back = np.flatnonzero(np.diff(td) < 0)
        if back.size:
            k = int(back[0]) + 1
            raise RawFormatError(
                f"{where}: row {k}: timestamp {td[k].item()!r} s goes backwards (previous {td[k - 1].item()!r} s)"
            )
        early = np.flatnonzero(td < ts)
        if early.size:
            k = int(early[0])
            raise RawFormatError(
                f"{where}: row {k}: t_done_s {td[k].item()!r} is before t_start_s {ts[k].item()!r}"
            )
        tgt = np.asarray(self.forecast_target).reshape(-1)
        fb = _f64(self.forecast_boxes_xywh, (4,))
        ft = _f64(self.forecast_t_made_s).reshape(-1)
        fo = np.asarray(self.forecast_based_on).reshape(-1)
        k = tgt.shape[0]
        if fb.shape != (k, 4) or ft.shape != (k,) or fo.shape != (k,):
            raise RawFormatError(f"{where}: forecast arrays have mismatched lengths")
        if k:
            if not np.all(tgt == np.round(tgt)) or np.any(tgt < 0):
                bad = int(np.flatnonzero((tgt != np.round(tgt)) | (tgt < 0))[0])
                raise RawFormatError(
                    f"{where}: forecast {bad}: target frame {tgt[bad].item()!r} is not a frame index"
                )
            _check_boxes(fb, where, "forecast")
            bad = np.flatnonzero(~np.isfinite(ft))
            if bad.size:
                raise RawFormatError(f"{where}: forecast {bad[0]}: t_made_s is {ft[bad[0]].item()!r}")
        for name, arr in (
            ("frame_index", fi),
            ("t_start_s", ts),
            ("t_done_s", td),
            ("boxes_xywh", boxes),
            ("scores", scores),
            ("forecast_target", tgt.astype(np.int64)),
            ("forecast_boxes_xywh", fb),
            ("forecast_t_made_s", ft),
            ("forecast_based_on", fo.astype(np.int64)),
        ):
            arr = np.ascontiguousarray(arr)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if not self.fps > 0:
            raise RawFormatError(f"{where}: fps must be > 0, got {self.fps}")

    @property
    def n_results(self) -> int:
        return int(self.frame_index.shape[0])

    @property
    def has_forecasts(self) -> bool:
        return int(self.forecast_target.shape[0]) > 0

    @property
    def runtime_s(self) -> np.ndarray:
        return self.t_done_s - self.t_start_s

    def with_names(self, video: str | None = None, tracker: str | None = None) -> RawSequence:
        return _replace(self, video=video or self.video, tracker=tracker or self.tracker)

    @classmethod
    def from_results(
        cls,
        video: str,
        tracker: str,
        fps: float,
        results: Sequence[TrackResult],
        predictions: Iterable[Prediction] = (),
        meta: Mapping[str, Any] | None = None,
        source: str = "",
    ) -> RawSequence:
        preds = list(predictions)
        return cls(
            video=video,
            tracker=tracker,
            fps=fps,
            frame_index=np.array([r.frame_index for r in results], np.int64),
            t_start_s=np.array([r.t_start_s for r in results]),
            t_done_s=np.array([r.t_done_s for r in results]),
            boxes_xywh=np.array([r.box.to_xywh() for r in results]).reshape(-1, 4),
            scores=np.array([r.score for r in results]),
            forecast_target=np.array([p.target_frame for p in preds]),
            forecast_boxes_xywh=np.array([p.box.to_xywh() for p in preds]).reshape(-1, 4),
            forecast_t_made_s=np.array([p.t_made_s for p in preds]),
            forecast_based_on=np.array([p.based_on_frame for p in preds], np.int64),
            meta=dict(meta or {}),
            source=source,
        )


def _replace(raw: RawSequence, **changes: Any) -> RawSequence:
    import dataclasses

    return dataclasses.replace(raw, **changes)


def _check_boxes(boxes: np.ndarray, where: str, what: str) -> None:
    finite = np.isfinite(boxes).all(axis=1)
    if not finite.all():
        k = int(np.flatnonzero(~finite)[0])
        raise RawFormatError(f"{where}: {what} {k}: box {boxes[k].tolist()} is not finite")
    neg = (boxes[:, 2] < 0) | (boxes[:, 3] < 0)
    if neg.any():
        k = int(np.flatnonzero(neg)[0])
        raise RawFormatError(f"{where}: {what} {k}: box {boxes[k].tolist()} has a negative size")


# ----------------------------------------------------------------------------------------------
# JSON lines
# ----------------------------------------------------------------------------------------------
def _num(v: float) -> float:
    return float(v)


class RawWriter:
    """Writes one video's JSON-lines raw file, one flushed line per record (crash-safe up to a line).

    Use as a context manager; ``write_result`` takes a :class:`TrackResult` and the forecasts made
    from it. ``write_record`` appends a record of another type (e.g. a flight log's telemetry).
    """

    def __init__(
        self, path: str | Path, video: str, tracker: str, fps: float, meta: Mapping[str, Any] | None = None
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: IO[str] | None = open(self.path, "w", encoding="utf-8")  # noqa: SIM115
        self._line(
            {
                "type": "header",
                "schema": SCHEMA,
                "version": SCHEMA_VERSION,
                "video": video,
                "tracker": tracker,
                "fps": float(fps),
                "meta": dict(meta or {}),
            }
        )

    def _line(self, obj: Mapping[str, Any]) -> None:
        if self._f is None:
            raise ValueError(f"{self.path}: writer is closed")
        self._f.write(json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n")
        self._f.flush()

    def write_result(self, result: TrackResult, predictions: Iterable[Prediction] = ()) -> None:
        rec: dict[str, Any] = {
            "type": "result",
            "frame_index": int(result.frame_index),
            "t_start_s": _num(result.t_start_s),
            "t_done_s": _num(result.t_done_s),
            "box_xywh": [_num(v) for v in result.box.to_xywh()],
            "score": _num(result.score),
        }
        preds = [
            {
                "target_frame": _target_int(p.target_frame, self.path),
                "box_xywh": [_num(v) for v in p.box.to_xywh()],
                "t_made_s": _num(p.t_made_s),
            }
            for p in predictions
        ]
        if preds:
            rec["predictions"] = preds
        self._line(rec)

    def write_prediction(self, prediction: Prediction) -> None:
        self._line(
            {
                "type": "prediction",
                "target_frame": _target_int(prediction.target_frame, self.path),
                "box_xywh": [_num(v) for v in prediction.box.to_xywh()],
                "t_made_s": _num(prediction.t_made_s),
                "based_on_frame": int(prediction.based_on_frame),
            }
        )

    def write_record(self, type: str, payload: Mapping[str, Any]) -> None:
        if type in ("header", "result", "prediction"):
            raise ValueError(f"use the dedicated method for {type!r} records")
        self._line({"type": type, **payload})

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> RawWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _target_int(t: float, where: Path) -> int:
    if not math.isfinite(t) or t != round(t):
        raise RawFormatError(f"{where}: forecast target frame {t!r} is not a whole frame index")
    return round(t)


def write_raw_jsonl(raw: RawSequence, path: str | Path) -> Path:
    """Write ``raw`` as JSON lines (forecasts go into the result record they were based on, if any)."""
    path = Path(path)
    by_based: dict[int, list[int]] = {}
    loose: list[int] = []
    result_rows = {int(f): k for k, f in enumerate(raw.frame_index)}
    for j, b in enumerate(raw.forecast_based_on):
        (by_based.setdefault(int(b), []) if int(b) in result_rows else loose).append(j)
    with RawWriter(path, raw.video, raw.tracker, raw.fps, raw.meta) as w:
        for k in range(raw.n_results):
            rec: dict[str, Any] = {
                "type": "result",
                "frame_index": int(raw.frame_index[k]),
                "t_start_s": float(raw.t_start_s[k]),
                "t_done_s": float(raw.t_done_s[k]),
                "box_xywh": [float(v) for v in raw.boxes_xywh[k]],
                "score": float(raw.scores[k]),
            }
            js = by_based.get(int(raw.frame_index[k]), [])
            if js:
                rec["predictions"] = [
                    {
                        "target_frame": int(raw.forecast_target[j]),
                        "box_xywh": [float(v) for v in raw.forecast_boxes_xywh[j]],
                        "t_made_s": float(raw.forecast_t_made_s[j]),
                    }
                    for j in js
                ]
            w._line(rec)
        for j in loose:
            w._line(
                {
                    "type": "prediction",
                    "target_frame": int(raw.forecast_target[j]),
                    "box_xywh": [float(v) for v in raw.forecast_boxes_xywh[j]],
                    "t_made_s": float(raw.forecast_t_made_s[j]),
                    "based_on_frame": int(raw.forecast_based_on[j]),
                }
            )
        for rec in raw.other_records:
            w._line(rec)
    return path


def _field(rec: Mapping[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    if key not in rec:
        raise RawFormatError(f"{where}: missing field {key!r}")
    v = rec[key]
    if isinstance(v, bool) or not isinstance(v, kind):
        raise RawFormatError(f"{where}: field {key!r} has the wrong type ({v!r})")
    return v


def _box(rec: Mapping[str, Any], where: str) -> list[float]:
    b = _field(rec, "box_xywh", list, where)
    if len(b) != 4 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in b):
        raise RawFormatError(f"{where}: box_xywh must be 4 numbers, got {b!r}")
    return [float(v) for v in b]


def read_raw_jsonl(path: str | Path, allow_truncated: bool = True) -> RawSequence:
    """Read a JSON-lines raw file (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RawFormatError(f"{path}: cannot read: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise RawFormatError(f"{path}: not UTF-8 text ({exc})") from exc
    lines = text.split("\n")
    complete_last = text.endswith("\n")
    if complete_last:
        lines = lines[:-1]
    truncated = False
    header: Mapping[str, Any] | None = None
    fi, ts, td, boxes, scores = [], [], [], [], []
    ftgt, fbox, ftm, fbase = [], [], [], []
    others: list[Mapping[str, Any]] = []
    for n, line in enumerate(lines, start=1):
        is_last = n == len(lines)
        where = f"{path}: line {n}"
        if not line.strip():
            raise RawFormatError(f"{where}: empty line")
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            if is_last and not complete_last and header is not None:
                truncated = True
                if not allow_truncated:
                    raise RawFormatError(f"{where}: truncated last record (writer killed?)") from exc
                log.warning("%s: truncated last record ignored (writer killed mid-line?)", where)
                break
            raise RawFormatError(f"{where}: not valid JSON: {exc.msg}") from exc
        if not isinstance(rec, dict):
            raise RawFormatError(f"{where}: a record must be a JSON object")
        kind = rec.get("type")
        if header is None:
            if kind != "header" or rec.get("schema") != SCHEMA:
                raise RawFormatError(f"{where}: expected a {SCHEMA!r} header record first")
            if rec.get("version") != SCHEMA_VERSION:
                raise RawFormatError(f"{where}: unsupported schema version {rec.get('version')!r}")
            _field(rec, "video", str, where)
            _field(rec, "tracker", str, where)
            fps = _field(rec, "fps", (int, float), where)
            if not fps > 0:
                raise RawFormatError(f"{where}: fps must be > 0")
            header = rec
            continue
        if kind == "result":
            frame = _field(rec, "frame_index", int, where)
            fi.append(frame)
            ts.append(float(_field(rec, "t_start_s", (int, float), where)))
            td.append(float(_field(rec, "t_done_s", (int, float), where)))
            boxes.append(_box(rec, where))
            scores.append(float(_field(rec, "score", (int, float), where)))
            for p in rec.get("predictions", []) or []:
                if not isinstance(p, dict):
                    raise RawFormatError(f"{where}: predictions must be objects")
                ftgt.append(_field(p, "target_frame", int, where))
                fbox.append(_box(p, where))
                ftm.append(float(_field(p, "t_made_s", (int, float), where)))
                fbase.append(frame)
        elif kind == "prediction":
            ftgt.append(_field(rec, "target_frame", int, where))
            fbox.append(_box(rec, where))
            ftm.append(float(_field(rec, "t_made_s", (int, float), where)))
            fbase.append(_field(rec, "based_on_frame", int, where))
        elif kind == "header":
            raise RawFormatError(f"{where}: a second header")
        elif isinstance(kind, str):
            others.append(rec)
        else:
            raise RawFormatError(f"{where}: record without a 'type'")
    if header is None:
        raise RawFormatError(f"{path}: empty file (no header)")
    if not fi:
        raise RawFormatError(f"{path}: video {header['video']!r}: no result records")
    return RawSequence(
        video=header["video"],
        tracker=header["tracker"],
        fps=float(header["fps"]),
        frame_index=np.array(fi, np.int64),
        t_start_s=np.array(ts),
        t_done_s=np.array(td),
        boxes_xywh=np.array(boxes),
        scores=np.array(scores),
        forecast_target=np.array(ftgt, np.int64),
        forecast_boxes_xywh=np.array(fbox).reshape(-1, 4),
        forecast_t_made_s=np.array(ftm),
        forecast_based_on=np.array(fbase, np.int64),
        source=str(path),
        truncated_tail=truncated,
        other_records=tuple(others),
        meta=dict(header.get("meta") or {}),
    )


# ----------------------------------------------------------------------------------------------
# Official pickles
# ----------------------------------------------------------------------------------------------
_ALLOWED_GLOBALS = {
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.numeric", "_frombuffer"),
}


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, f: IO[bytes], where: str) -> None:
        super().__init__(f)
        self._where = where

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _ALLOWED_GLOBALS:
            return super().find_class(module, name)
        raise RawFormatError(
            f"{self._where}: refused to load {module}.{name}: raw-result pickles may hold only plain"
            " containers, numbers, strings and numpy arrays"
        )

    def persistent_load(self, pid: Any) -> Any:
        raise RawFormatError(f"{self._where}: refused persistent reference {pid!r} in pickle")


def restricted_load(data: bytes, where: str = "<bytes>") -> Any:
    """Unpickle ``data`` admitting only plain containers, numbers, strings and numpy arrays."""
    try:
        obj = _RestrictedUnpickler(io.BytesIO(data), where).load()
    except RawFormatError:
        raise
    except (
        EOFError,
        pickle.UnpicklingError,
        ValueError,
        TypeError,
        IndexError,
        KeyError,
        AttributeError,
    ) as exc:
        raise RawFormatError(f"{where}: not a readable pickle (truncated or corrupt): {exc!r}") from exc
    _check_plain(obj, where)
    return obj


def _check_plain(obj: Any, where: str, depth: int = 0) -> None:
    if depth > 20:
        raise RawFormatError(f"{where}: pickle nests too deeply")
    if obj is None or isinstance(obj, (bool, int, float, str, bytes, np.generic)):
        return
    if isinstance(obj, np.ndarray):
        if obj.dtype == object:
            for v in obj.ravel():
                _check_plain(v, where, depth + 1)
        return
    if isinstance(obj, (list, tuple, set, frozenset)):
        for v in obj:
            _check_plain(v, where, depth + 1)
        return
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_plain(k, where, depth + 1)
            _check_plain(v, where, depth + 1)
        return
    raise RawFormatError(f"{where}: unexpected {type(obj).__name__} in pickle")


_VANILLA = ("results_raw", "timestamps", "input_fidx", "runtime")
_PREDICTIVE = ("results_raw_t", "timestamps_t", "input_fidx_t", "runtime_all", "results_raw_p")


def _array(obj: Any, where: str, key: str, cols: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(obj, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise RawFormatError(f"{where}: '{key}' is not numeric ({exc})") from exc
    if cols is None and arr.ndim != 1:
        raise RawFormatError(f"{where}: '{key}' must be a flat list, got shape {arr.shape}")
    if cols is not None and (arr.ndim != 2 or arr.shape[1] != cols):
        raise RawFormatError(f"{where}: '{key}' must be rows of {cols} values, got shape {arr.shape}")
    return arr


def read_official_pickle(
    path: str | Path, video: str | None = None, tracker: str | None = None, fps: float = 30.0
) -> RawSequence:
    """Read an official per-video pickle (vanilla or predictive layout) with the restricted unpickler.

    ``video`` and ``tracker`` default to the file stem and the parent folder's name.
    """
    path = Path(path)
    video = video or path.stem
    tracker = tracker or path.parent.name
    where = f"{path}: video {video!r}"
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RawFormatError(f"{path}: cannot read: {exc.strerror}") from exc
    obj = restricted_load(data, str(path))
    if not isinstance(obj, dict):
        raise RawFormatError(f"{where}: expected a dict, got {type(obj).__name__}")
    if all(k in obj for k in _PREDICTIVE):
        keys = _PREDICTIVE
    elif all(k in obj for k in _VANILLA):
        keys = _VANILLA
    else:
        raise RawFormatError(
            f"{where}: neither the vanilla ({', '.join(_VANILLA)}) nor the predictive"
            f" ({', '.join(_PREDICTIVE)}) layout; keys are {sorted(map(str, obj))}"
        )
    boxes = _array(obj[keys[0]], where, keys[0], 4) if len(obj[keys[0]]) else np.zeros((0, 4))
    stamps = _array(obj[keys[1]], where, keys[1])
    fidx = _array(obj[keys[2]], where, keys[2])
    runtime = _array(obj[keys[3]], where, keys[3])
    m = len(stamps)
    for key, arr in ((keys[0], boxes), (keys[2], fidx)):
        if len(arr) != m:
            raise RawFormatError(f"{where}: '{key}' has {len(arr)} rows but '{keys[1]}' has {m}")
    if len(runtime) != m:
        if keys is _VANILLA:
            raise RawFormatError(f"{where}: 'runtime' has {len(runtime)} rows but 'timestamps' has {m}")
        log.debug("%s: runtime_all has %d rows for %d results; t_start_s = t_done_s", where, len(runtime), m)
        runtime = np.zeros(m)
    bad = np.flatnonzero(~np.isfinite(runtime) | (runtime < 0))
    if bad.size:
        raise RawFormatError(f"{where}: row {bad[0]}: runtime {runtime[bad[0]].item()!r} is not a duration")
    ftgt: list[int] = []
    fbox: list[list[float]] = []
    ftm: list[float] = []
    fbase: list[int] = []
    if keys is _PREDICTIVE:
        ftgt, fbox, ftm, fbase = _official_forecasts(obj["results_raw_p"], where)
    return RawSequence(
        video=video,
        tracker=tracker,
        fps=fps,
        frame_index=fidx,
        t_start_s=stamps - runtime,
        t_done_s=stamps,
        boxes_xywh=boxes,
        scores=np.ones(m),
        forecast_target=np.array(ftgt, np.int64),
        forecast_boxes_xywh=np.array(fbox).reshape(-1, 4),
        forecast_t_made_s=np.array(ftm),
        forecast_based_on=np.array(fbase, np.int64),
        source=str(path),
        meta={"layout": "official-predictive" if keys is _PREDICTIVE else "official"},
    )


def _official_forecasts(p: Any, where: str) -> tuple[list[int], list[list[float]], list[float], list[int]]:
    if not isinstance(p, dict):
        raise RawFormatError(f"{where}: 'results_raw_p' must be a dict")
    if "forecasts_all" in p:  # written by this project: every forecast, not only the σ=0 survivor
        rows = (
            _array(p["forecasts_all"], where, "results_raw_p.forecasts_all", 7)
            if len(p["forecasts_all"])
            else np.zeros((0, 7))
        )
        return (
            [int(v) for v in rows[:, 0]],
            rows[:, 3:7].tolist(),
            rows[:, 1].tolist(),
            [int(v) for v in rows[:, 2]],
        )
    boxes, times = p.get("boxes_eva"), p.get("time")
    if not isinstance(boxes, dict) or not isinstance(times, dict):
        raise RawFormatError(f"{where}: 'results_raw_p' needs dicts 'boxes_eva' and 'time'")
    tgt, bx, tm = [], [], []
    for key in sorted(boxes, key=lambda k: int(float(k))):
        if key not in times:
            raise RawFormatError(f"{where}: forecast for frame {key!r} has no entry in results_raw_p['time']")
        b = np.asarray(boxes[key], dtype=np.float64).reshape(-1)
        if b.shape != (4,):
            raise RawFormatError(
                f"{where}: forecast for frame {key!r}: box must have 4 values, got {b.shape}"
            )
        try:
            tgt.append(int(str(key)))
        except ValueError:
            raise RawFormatError(f"{where}: forecast key {key!r} is not a frame index") from None
        bx.append(b.tolist())
        tm.append(float(times[key]))
    extra = sorted(set(times) - set(boxes))
    if extra:
        raise RawFormatError(f"{where}: results_raw_p['time'] has frames without boxes: {extra[:5]}")
    return tgt, bx, tm, [-1] * len(tgt)


def write_official_pickle(raw: RawSequence, path: str | Path, predictive: bool | None = None) -> Path:
    """Write ``raw`` in the official layout (predictive when it has forecasts, unless told).

    The predictive layout's ``results_raw_p['boxes_eva']`` / ``['time']`` hold, per target frame,
    the freshest forecast made before that frame's world time (the official ``update_pred``
    rule). Every forecast is also stored under ``results_raw_p['forecasts_all']`` as rows
    ``[target_frame, t_made_s, based_on_frame, x, y, w, h]`` (the official tools ignore the key), so
    that reading the pickle back gives the same σ sweep as the JSON-lines file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pred = raw.has_forecasts if predictive is None else predictive
    boxes = [[float(v) for v in b] for b in raw.boxes_xywh]
    stamps = [float(v) for v in raw.t_done_s]
    fidx = [int(v) for v in raw.frame_index]
    runtime = [float(v) for v in raw.runtime_s]
    if pred:
        eva: dict[str, list[float]] = {}
        when: dict[str, float] = {}
        order = np.lexsort((raw.forecast_t_made_s, raw.forecast_target))
        for j in order:
            t = int(raw.forecast_target[j])
            tm = float(raw.forecast_t_made_s[j])
            if tm < t / raw.fps:
                eva[str(t)] = [float(v) for v in raw.forecast_boxes_xywh[j]]
                when[str(t)] = tm
        rows = [
            [
                int(raw.forecast_target[j]),
                float(raw.forecast_t_made_s[j]),
                int(raw.forecast_based_on[j]),
                *(float(v) for v in raw.forecast_boxes_xywh[j]),
            ]
            for j in range(len(raw.forecast_target))
        ]
        obj: dict[str, Any] = {
            "results_raw_t": boxes,
            "timestamps_t": stamps,
            "input_fidx_t": fidx,
            "runtime_all": runtime,
            "results_raw_p": {"boxes_eva": eva, "time": when, "boxes_co": {}, "forecasts_all": rows},
        }
    else:
        obj = {"results_raw": boxes, "timestamps": stamps, "input_fidx": fidx, "runtime": runtime}
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        pickle.dump(obj, f, protocol=4)
    os.replace(tmp, path)
    return path


def read_raw(path: str | Path, tracker: str | None = None, fps: float = 30.0) -> RawSequence:
    """Read a raw file by its suffix: ``.pkl`` (official) or ``.jsonl`` (this project's)."""
    path = Path(path)
    if path.suffix == ".pkl":
        return read_official_pickle(path, tracker=tracker, fps=fps)
    if path.suffix == ".jsonl":
        return read_raw_jsonl(path)
    raise RawFormatError(f"{path}: unknown raw-result suffix (expected .pkl or .jsonl)")
