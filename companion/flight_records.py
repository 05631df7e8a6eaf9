"""The records the companion puts in its flight log, built in one place.

:class:`~companion.app.Companion` hands this module what it knows after a step (the tracker's
observations, the pipeline, the newest frame, the vehicle and gimbal state, ground truth, the
sent commands) and writes what comes back with :class:`~pvtpp.records.flightlog.FlightLogWriter`:
typed :class:`~pvtpp.records.flightlog.FlightRecord` per observation, a :class:`RedrawnForecast`
per arriving frame, and a ``command`` record per command **as it is sent**
(:data:`COMMAND_RECORD`: ``{"type": "command", "t_s": ..., "command": ..., "v": [...]}``, one short
line each, so a kill loses at most the line being written, never the commands of a frame stall).
The format itself (field names, rounding, JSON) is :mod:`pvtpp.records.flightlog`'s; the
rounding of the values the companion adds (command values, gimbal angles, forecast times) is here.
:func:`logged_commands` reads the commands of a log back (``command`` records, and the
``commands`` lists older logs carried inside their frame records).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from companion.forecast_guard import GuardDecision
from companion.pipeline import Observation, TrackingPipeline
from companion.sources.base import Frame
from pvtpp.records.flightlog import FlightLog, FlightRecord, Forecast, box_or_none, cle_px, num_or_none
from pvtpp.schedule import forecast_horizon
from pvtpp.types import Box

__all__ = [
    "COMMAND_RECORD",
    "FORECAST_GUARD_RECORD",
    "LoggedCommand",
    "RedrawnForecast",
    "flight_records",
    "forecast_count",
    "forecasts",
    "guard_record",
    "loggable",
    "logged_commands",
    "redrawn_forecast",
    "round_or_none",
]


def round_or_none(v: float) -> float | None:
    """A logged number: rounded to 6 decimals, None when not finite."""
    return round(v, 6) if math.isfinite(v) else None


def loggable(box: Box) -> bool:
    """A forecast box the flight log can hold (finite, sizes not negative)."""
    return box.is_finite() and box.w_px >= 0 and box.h_px >= 0


def forecast_count(latency_s: float, fps: float) -> int:
    """How many frames a result's logged forecasts cover: :func:`pvtpp.schedule.forecast_horizon`
    (the bench runner's rule too) for a latency of ``latency_s`` at ``fps``."""
    return forecast_horizon(latency_s * fps)


#: the flight-log record type of one command sent to the vehicle
COMMAND_RECORD = "command"

#: the flight-log record type of the forecast guard's decision on one tracker result
#: (:mod:`companion.forecast_guard`): ``{"type": "forecast_guard", "frame_index": ..., "guard":
#: "used" | "blended" | "fallback", "error": ..., "hold_error": ..., "weight": ...}``
FORECAST_GUARD_RECORD = "forecast_guard"


def guard_record(d: GuardDecision) -> dict[str, Any]:
    """The payload of a ``forecast_guard`` record (disagreements in box sizes, None when unknown)."""
    return {
        "frame_index": d.frame_index,
        "guard": d.state,
        "error": round_or_none(d.error),
        "hold_error": round_or_none(d.hold_error),
        "weight": round_or_none(d.weight),
    }


@dataclass(frozen=True)
class LoggedCommand:
    """One setpoint or message sent to the vehicle (a ``command`` record of the flight log)."""

    t_s: float  # companion clock
    kind: str  # velocity_body / gimbal_rate / gimbal_angle / follow_target
    values: tuple[float, ...]

    def as_record(self) -> dict[str, Any]:
        """The payload of its ``command`` record (``FlightLogWriter.write_record``)."""
        return {"t_s": round(self.t_s, 6), "command": self.kind, "v": [round_or_none(v) for v in self.values]}

    @classmethod
    def from_log(cls, d: Mapping[str, Any], kind_key: str = "command") -> LoggedCommand:
        """From a ``command`` record (or, ``kind_key="type"``, an older log's embedded entry)."""
        vals = d.get("v")
        if not isinstance(vals, list):
            raise ValueError(f"command record without a value list: {d!r}")
        return cls(
            float(d["t_s"]), str(d[kind_key]), tuple(math.nan if v is None else float(v) for v in vals)
        )


def logged_commands(flight: FlightLog) -> list[LoggedCommand]:
    """Every command of a flight log read by :func:`~pvtpp.records.flightlog.read_flight_log`, in
    file order: its ``command`` records, or the ``commands`` lists of an older log's frame records."""
    out = [
        LoggedCommand.from_log(d, "type")
        for r in flight.records
        for d in r.commands
        if isinstance(d, Mapping) and "v" in d
    ]
    out += [LoggedCommand.from_log(d) for d in flight.other_records if d.get("type") == COMMAND_RECORD]
    return out


@dataclass(frozen=True)
class RedrawnForecast:
    """A rawio ``prediction`` line: a forecast made when a frame arrived, between results."""

    target_frame: int
    box_xywh: tuple[float, float, float, float]
    t_made_s: float  # world seconds
    based_on_frame: int


def redrawn_forecast(pipe: TrackingPipeline, frame: Frame, now_s: float) -> RedrawnForecast | None:
    """The forecast for a frame that just arrived, drawn for that frame's camera attitude.

    A stabilised forecast is the target's direction in the world; the pixels it falls on depend
    on where the camera points. The forecasts logged with the last result used the attitude of
    the newest frame then; this one uses the frame's own header, which the companion has now,
    before the next exposure. (Raw-image forecasts gain nothing from it and are not redrawn.)
    The predictor's state is the one the last result left, so this is a reprojection of the
    same forecast; it is stamped at the frame's arrival (no emulated predictor cost: an
    implementation keeps the stabilised forecast and only redraws it, microseconds).
    """
    if not pipe.active or not pipe.stabilised:
        return None
    preds = pipe.predict_frames([float(frame.frame_index)])
    if not preds:
        return None
    p = preds[0]
    if not loggable(p.box):
        return None
    return RedrawnForecast(frame.frame_index, p.box.to_xywh(), pipe.world_s(now_s), p.based_on_frame)


def forecasts(pipe: TrackingPipeline, o: Observation, n: int | None = None) -> tuple[Forecast, ...]:
    """The forecasts made when ``o`` became available, for ``n`` frames from the current one
    (default: enough to reach the next result if it takes as long as this one, at least 3).

    The first is the frame being shown at t_done (the newest exposed by then): under the e-LAE
    pairing its estimate is whatever is known before the next exposure, so a forecast made now
    is the freshest one for it; skipping it would score that frame on an older forecast.
    """
    if not pipe.active:
        return ()
    first = math.floor(pipe.frame_at(o.t_done_s) + 1e-6)  # a result exactly at an exposure: that frame
    if n is None:
        n = forecast_count(o.t_done_s - o.t_start_s, pipe.predictor.fps)
    targets = [float(first + k) for k in range(n)]
    preds = pipe.predict_frames(targets)
    if preds is None:
        return ()
    t_made = round(pipe.world_s(o.t_done_s), 9)
    return tuple(
        Forecast(float(int(p.target_frame)), tuple(float(v) for v in p.box.to_xywh()), t_made, o.frame_index)
        for p in preds
        if loggable(p.box)
    )


def flight_records(
    observations: Sequence[Observation],
    *,
    pipe: TrackingPipeline,
    newest: Frame | None,
    status: str,
    gimbal_deg: tuple[float, float],
    vehicle: dict[str, Any],
    ground_truth: Any,
) -> Iterator[FlightRecord]:
    """One record per observation, oldest first; the last one also carries the controller's box
    for the newest frame (``pred_*``, the latency-aware pairing). Commands are records of their
    own (written as sent), so ``commands`` stays empty.

    ``gimbal_deg`` is (pitch, yaw); ``ground_truth`` has ``box_xywh(frame_index)`` (or is None).
    Records are made one at a time, as the caller takes them (each asks the predictor for its
    forecasts when it is made).
    """
    if not observations:
        return
    pred_frame = newest.frame_index if newest is not None else None
    pred = pipe.predict_at(newest.t_capture_s) if newest is not None else None
    gimbal = {"pitch_deg": round_or_none(gimbal_deg[0]), "yaw_deg": round_or_none(gimbal_deg[1])}
    offset = pipe.world_s(0.0) * -1.0
    for i, o in enumerate(observations):
        last = i == len(observations) - 1
        box = box_or_none(o.box) if o.output is not None else None
        gt = ground_truth.box_xywh(o.frame_index) if ground_truth is not None else None
        gtp = ground_truth.box_xywh(pred_frame) if (ground_truth is not None and last) else None
        pbox = box_or_none(pred.box) if (pred is not None and last) else None
        score = num_or_none(o.output.score) if o.output is not None else None
        yield FlightRecord(
            frame_index=o.frame_index,
            t_capture_s=round(pipe.world_s(o.t_capture_s), 9),
            t_start_s=round(pipe.world_s(o.t_start_s), 9),
            t_done_s=round(pipe.world_s(o.t_done_s), 9),
            box_xywh=box if (box is not None and box[2] >= 0 and box[3] >= 0) else None,
            score=score,
            status=status,
            valid=o.valid,
            reason=o.reason,
            predictions=forecasts(pipe, o) if o.valid else (),
            predictor_latency_s=round(o.predictor_latency_s, 9),
            pred_frame=pred_frame if last else None,
            pred_box_xywh=pbox,
            pred_source=pred.source.value if (pred is not None and last) else None,
            vehicle=vehicle,
            gimbal=gimbal,
            gt_xywh=gt,
            gt_pred_xywh=gtp,
            cle_px=cle_px(box, gt),
            cle_pred_px=cle_px(pbox, gtp),
            clock_offset_s=round(offset, 9),
        )
