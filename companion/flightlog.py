"""The flight log: one JSON line per processed frame, append-only and crash-safe.

It is a raw-results file of the benchmark (:mod:`pvtpp.bench.rawio`, schema ``pvtpp.raw``), so
``pvtpp bench eval`` scores a flight and the replay source can re-run one:

* line 1, the rawio header (``"type": "header"``, schema, version, video, tracker, fps, meta);
* one line per processed frame: ``"type": "result"`` when the tracker gave a finite box (the
  rawio fields ``frame_index``, ``t_start_s``, ``t_done_s``, ``box_xywh``, ``score``,
  ``predictions`` plus the flight's own fields below), or ``"type": "flight_frame"`` with
  ``box_xywh: null`` when it did not (NaN, tracker error), which rawio keeps as an other record;
* rawio ``"type": "prediction"`` lines (``target_frame``, ``box_xywh``, ``t_made_s``,
  ``based_on_frame``) for forecasts made between results: with ego-motion compensation, each
  arriving frame's forecast redrawn for that frame's own camera attitude.

Flight fields: ``t_capture_s``, ``status`` (ACTIVE / COASTING / LOST / IDLE), ``valid`` and
``reason``, ``pred_frame`` / ``pred_box_xywh`` (the controller's box for the newest frame when the
result became available: the latency-aware pairing), ``commands`` (everything sent since the
previous record), ``vehicle`` and ``gimbal`` state, ``gt_xywh`` / ``gt_pred_xywh`` and ``cle_px`` /
``cle_pred_px`` when ground truth is known, ``predictor_latency_s`` and ``clock_offset_s``.

Times are world seconds (frame ``f`` at ``f / fps``), as rawio wants; ``clock_offset_s`` is the
companion clock minus world time (0 in lockstep with the sim). Each record is one ``write`` of a
complete line, flushed at once: after ``kill -9`` the file holds every record written (the kernel
keeps the page cache); at most a partial last line, which the readers report and drop. Missing
values are JSON ``null`` (never NaN).
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pvtpp.bench.rawio import SCHEMA, SCHEMA_VERSION
from pvtpp.types import Box

log = logging.getLogger(__name__)

FLIGHT_FORMAT = "pvtpp-flightlog/1"  # the flight fields on top of rawio

__all__ = [
    "FLIGHT_FORMAT",
    "SCHEMA",
    "CleSummary",
    "FlightLog",
    "FlightLogError",
    "FlightLogWriter",
    "FlightRecord",
    "cle_px",
    "read_annotations",
    "read_flight_log",
    "summarize_cle",
]


class FlightLogError(ValueError):
    """A flight log or annotation file that cannot be read; names the file and line."""


def box_or_none(box: Box | None) -> list[float] | None:
    if box is None or not box.is_finite():
        return None
    return [float(v) for v in box.to_xywh()]


def num_or_none(v: float | None) -> float | None:
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass(frozen=True)
class FlightRecord:
    frame_index: int
    t_capture_s: float
    t_start_s: float
    t_done_s: float
    box_xywh: list[float] | None  # raw tracker box (None when the tracker gave no finite box)
    score: float | None
    status: str  # tracking state after this frame: ACTIVE / COASTING / LOST / IDLE
    valid: bool = True
    reason: str = ""
    predictions: list[dict[str, Any]] = field(default_factory=list)  # rawio forecasts
    predictor_latency_s: float = 0.0
    pred_frame: float | None = None  # frame index the controller's box is for
    pred_box_xywh: list[float] | None = None
    pred_source: str | None = None
    commands: list[dict[str, Any]] = field(default_factory=list)  # sent since the previous record
    vehicle: dict[str, Any] = field(default_factory=dict)
    gimbal: dict[str, Any] = field(default_factory=dict)
    gt_xywh: list[float] | None = None  # ground truth of frame_index (simulation)
    gt_pred_xywh: list[float] | None = None  # ground truth of pred_frame
    cle_px: float | None = None
    cle_pred_px: float | None = None
    clock_offset_s: float = 0.0

    def to_json(self) -> str:
        kind = "result" if self.box_xywh is not None else "flight_frame"
        d = {"type": kind, **asdict(self)}
        if d["score"] is None:
            d["score"] = 0.0
        return json.dumps(d, allow_nan=False, separators=(",", ":"))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str) -> FlightRecord:
        names = set(cls.__dataclass_fields__)
        unknown = [k for k in d if k not in names and k != "type"]
        if unknown:
            raise FlightLogError(f"{where}: unknown field {unknown[0]!r}")
        try:
            return cls(**{k: v for k, v in d.items() if k != "type"})
        except TypeError as exc:
            raise FlightLogError(f"{where}: {exc}") from None

    @property
    def box(self) -> Box | None:
        return Box.from_xywh(self.box_xywh) if self.box_xywh else None

    @property
    def pred_box(self) -> Box | None:
        return Box.from_xywh(self.pred_box_xywh) if self.pred_box_xywh else None


def cle_px(a: Sequence[float] | None, b: Sequence[float] | None) -> float | None:
    """Centre distance of two xywh boxes, None if either is missing or not finite."""
    if a is None or b is None:
        return None
    vals = [*a, *b]
    if not all(math.isfinite(float(v)) for v in vals):
        return None
    return Box.from_xywh(a).center_distance_px(Box.from_xywh(b))


class FlightLogWriter:
    """Append-only writer; every :meth:`write` is one line, flushed (and fsynced if asked).

    Opening an existing non-empty log appends to it (its header stays the first line).
    """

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
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._f = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - kept open for the run
        self._fsync = fsync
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
                "meta": {"format": FLIGHT_FORMAT, **dict(meta or {})},
            }
            self._line(json.dumps(header, allow_nan=False, separators=(",", ":")))

    def _line(self, text: str) -> None:
        self._f.write(text + "\n")
        self._f.flush()
        if self._fsync:
            os.fsync(self._f.fileno())

    def write(self, record: FlightRecord) -> None:
        self._line(record.to_json())
        self.n_records += 1

    def write_prediction(
        self, target_frame: int, box_xywh: Sequence[float], t_made_s: float, based_on_frame: int
    ) -> None:
        """One rawio ``prediction`` line: a forecast made outside a result (e.g. when a frame arrived)."""
        vals = [float(v) for v in box_xywh]
        if len(vals) != 4 or not all(math.isfinite(v) for v in vals) or not math.isfinite(t_made_s):
            raise ValueError(
                f"forecast for frame {target_frame}: box {box_xywh!r} / t_made_s {t_made_s!r} not finite"
            )
        rec = {
            "type": "prediction",
            "target_frame": int(target_frame),
            "box_xywh": [round(v, 6) for v in vals],
            "t_made_s": round(float(t_made_s), 9),
            "based_on_frame": int(based_on_frame),
        }
        self._line(json.dumps(rec, allow_nan=False, separators=(",", ":")))
        self.n_predictions += 1

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self) -> FlightLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class FlightLog:
    path: Path
    header: dict[str, Any]
    records: list[FlightRecord]
    truncated_tail: bool  # the last line was partial (the writer was killed mid-line) and dropped


def read_flight_log(path: str | Path) -> FlightLog:
    """Read a log; a partial last line is dropped and reported, anything else bad raises."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FlightLogError(f"{path}: cannot read: {exc.strerror}") from exc
    lines = raw.split(b"\n")
    truncated = False
    if lines and lines[-1] == b"":
        lines.pop()
    elif lines:
        # no final newline: the writer died in the middle of this line
        truncated = True
        lines.pop()
        log.warning("%s: partial last line dropped (the writer stopped mid-record)", path)
    if not lines:
        raise FlightLogError(f"{path}: empty flight log (no header line)")
    try:
        header = json.loads(lines[0])
    except json.JSONDecodeError as exc:
        raise FlightLogError(f"{path}:1: header is not JSON: {exc.msg}") from None
    if not isinstance(header, dict) or header.get("type") != "header":
        raise FlightLogError(f"{path}:1: first line is not a {SCHEMA} header")
    if header.get("schema") != SCHEMA or header.get("version") != SCHEMA_VERSION:
        raise FlightLogError(
            f"{path}:1: schema {header.get('schema')!r} v{header.get('version')!r} is not {SCHEMA!r} v{SCHEMA_VERSION}"
        )
    records = []
    for i, line in enumerate(lines[1:], start=2):
        where = f"{path}:{i}"
        try:
            d = json.loads(line)
        except json.JSONDecodeError as exc:
            raise FlightLogError(f"{where}: not JSON: {exc.msg}") from None
        if not isinstance(d, dict) or not isinstance(d.get("type"), str):
            raise FlightLogError(f"{where}: not a record (a JSON object with a 'type')")
        if d["type"] not in ("result", "flight_frame"):
            continue  # other rawio record types (standalone predictions, events)
        records.append(FlightRecord.from_dict(d, where))
    return FlightLog(path, header, records, truncated)


def read_annotations(path: str | Path) -> list[list[float] | None]:
    """UAV123-style ground truth: one ``x,y,w,h`` line per frame (commas, tabs or spaces).

    ``NaN`` lines (target absent) become None. Frame ``i`` is line ``i`` (0-based).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise FlightLogError(f"{path}: cannot read: {exc.strerror}") from exc
    out: list[list[float] | None] = []
    for i, line in enumerate(text.splitlines(), start=1):
        parts = line.replace(",", " ").replace("\t", " ").split()
        if not parts:
            raise FlightLogError(f"{path}:{i}: empty annotation line")
        if len(parts) != 4:
            raise FlightLogError(f"{path}:{i}: expected 4 values x,y,w,h, got {len(parts)}")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise FlightLogError(f"{path}:{i}: not numbers: {line!r}") from None
        out.append(vals if all(math.isfinite(v) for v in vals) else None)
    return out


@dataclass(frozen=True)
class CleSummary:
    n_records: int
    n_scored: int
    mean_cle_px: float
    median_cle_px: float
    dp20: float  # fraction of scored records with CLE <= 20 px
    mean_cle_pred_px: float
    dp20_pred: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _gt_at(gt: Sequence[list[float] | None], frame: float | None) -> list[float] | None:
    if frame is None:
        return None
    i = round(frame)
    return gt[i] if 0 <= i < len(gt) else None


def rescore(records: Iterable[FlightRecord], gt: Sequence[list[float] | None]) -> list[FlightRecord]:
    """Records with gt / CLE fields recomputed against an annotation list."""
    from dataclasses import replace

    out = []
    for r in records:
        g = _gt_at(gt, r.frame_index)
        gp = _gt_at(gt, r.pred_frame)
        out.append(
            replace(
                r,
                gt_xywh=g,
                gt_pred_xywh=gp,
                cle_px=cle_px(r.box_xywh, g),
                cle_pred_px=cle_px(r.pred_box_xywh, gp),
            )
        )
    return out


def summarize_cle(records: Sequence[FlightRecord]) -> CleSummary:
    import numpy as np

    raw = np.array([r.cle_px for r in records if r.cle_px is not None], float)
    pred = np.array([r.cle_pred_px for r in records if r.cle_pred_px is not None], float)
    nan = float("nan")
    return CleSummary(
        n_records=len(records),
        n_scored=int(raw.size),
        mean_cle_px=float(raw.mean()) if raw.size else nan,
        median_cle_px=float(np.median(raw)) if raw.size else nan,
        dp20=float((raw <= 20.0).mean()) if raw.size else nan,
        mean_cle_pred_px=float(pred.mean()) if pred.size else nan,
        dp20_pred=float((pred <= 20.0).mean()) if pred.size else nan,
    )


def plot_cle(records: Sequence[FlightRecord], path: str | Path, title: str = "CLE over time") -> Path:
    """CLE-over-time plot (raw tracker box and the box the controller used) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    t = [r.t_done_s for r in records if r.cle_px is not None]
    c = [r.cle_px for r in records if r.cle_px is not None]
    tp = [r.t_done_s for r in records if r.cle_pred_px is not None]
    cp = [r.cle_pred_px for r in records if r.cle_pred_px is not None]
    ax.plot(t, c, lw=1, label="raw tracker box vs its frame")
    ax.plot(tp, cp, lw=1, label="controller's (predicted) box vs frame at use")
    ax.axhline(20.0, color="grey", ls=":", lw=1, label="20 px")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("CLE (px)")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
