"""Raw tracking results in memory: one tracker's output on one video, as arrays.

A :class:`RawSequence` holds every processed frame with its world times (``t_start_s``,
``t_done_s``; frame ``f`` is shown at ``f / fps``), box and score, plus the forecasts a predictor
made (target frame, box, time made, the frame they were based on). It is what the online runner
writes, what a flight log's results amount to, and what ``pvtpp bench eval`` scores. Construction
validates everything; :class:`RawFormatError` names the source, the video and the row.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pvtpp.fieldchecks import positive
from pvtpp.types import Prediction, TrackResult

__all__ = ["RawFormatError", "RawSequence"]


class RawFormatError(ValueError):
    """A raw-result or flight-log file that cannot be used; the message names the file and line
    (or the video and row)."""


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
        positive(f"{where}: fps", self.fps, error=RawFormatError)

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
