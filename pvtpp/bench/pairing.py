"""e-LAE pairing: which output counts for each ground-truth frame under a permitted latency σ.

For σ in ``sigmas`` (frame intervals; default 0, 0.02, ..., 1.0) and every ground-truth frame
``i``, the result is the latest tracker output whose timestamp (``t_done_s``) is at most
``(i + σ) / fps``; the first output's timestamp counts as 0, so frames before the first real output
get the init box (the official ``rt_eva_new.py`` rule). A forecast made for frame ``i`` before
``(i + σ) / fps`` (``t_made_s`` strictly earlier: the official ``update_pred`` keeps a forecast only
if made before its frame's time) stands instead, the most recently made one, but only where no newer
information is available: where it was made no earlier than that latest raw output (a forecast made
after an output is based on it; an output that arrived after the forecast, e.g. the tracker's own
box for frame ``i`` at a larger σ, wins). The official code pairs forecasts at σ = 0 only
(``rt_eva_pre.py``: a stored forecast wins); here they apply at every σ, and at σ = 0 the rule differs
from the official one only where an output arrived after the frame's last forecast available by then
(the forecasts made after that output were not ready in time, were not for this frame, or the gap
was not bridged); the official pairing keeps the older forecast there.

Everything is vectorised over frames and σ (one ``searchsorted`` per video for the raw outputs, a
cumulative count per target frame for the forecasts).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pvtpp.fieldchecks import positive
from pvtpp.records.flightlog import FlightRecord, Forecast
from pvtpp.records.raw import RawFormatError, RawSequence
from pvtpp.types import Box

__all__ = [
    "Estimate",
    "Pairing",
    "choose",
    "default_sigmas",
    "pair",
    "pair_changes",
    "pair_flight",
    "pair_loop",
    "parse_sigmas",
    "query_times",
]


def _grid(start: float, stop: float, step: float) -> np.ndarray:
    positive("σ step", step)
    if stop < start:
        raise ValueError(f"σ stop {stop} is below start {start}")
    n = int(np.floor((stop - start) / step + 1e-9)) + 1
    # start + k * step, the values np.arange(0, 1.01, 0.02) gives in the official code
    return start + np.arange(n) * step


def default_sigmas() -> np.ndarray:
    """0, 0.02, ..., 1.0 (51 values, 1.0 included as in the official code)."""
    return _grid(0.0, 1.0, 0.02)


def parse_sigmas(text: str) -> np.ndarray:
    """``start:stop:step`` (stop included) or a comma list ``0,0.5,1``."""
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            out = _grid(*parts)
        else:
            out = np.array([float(p) for p in text.split(",") if p.strip()])
    except ValueError:
        raise ValueError(f"--sigmas {text!r}: expected start:stop:step or a comma list of numbers") from None
    if out.size == 0 or not np.all(np.isfinite(out)) or np.any(out < 0):
        raise ValueError(f"--sigmas {text!r}: need at least one finite σ >= 0")
    return out


def _check(raw: RawSequence, n_frames: int) -> None:
    if raw.frame_index[-1] >= n_frames:
        k = int(np.flatnonzero(raw.frame_index >= n_frames)[0])
        raise RawFormatError(
            f"{raw.source or '<memory>'}: video {raw.video!r}: row {k}: frame index {raw.frame_index[k]}"
            f" is beyond the video's {n_frames} ground-truth frames"
        )


@dataclass(frozen=True, eq=False)
class Pairing:
    """The chosen box for every (σ, frame), stored as the points where the choice changes along σ.

    ``frames``, ``sigma_idx`` and ``box_idx`` list, frame-major then by σ, every point where the
    chosen box of a frame changes (σ index 0 of every frame included); between two points of a
    frame the choice stays. ``boxes`` stacks the raw outputs, then the forecasts.
    """

    frames: np.ndarray
    sigma_idx: np.ndarray
    box_idx: np.ndarray
    boxes: np.ndarray
    n_frames: int
    n_sigmas: int

    @classmethod
    def from_selection(cls, selection: np.ndarray, boxes: np.ndarray) -> Pairing:
        n_sig, n = selection.shape
        flat = np.ascontiguousarray(selection.T).ravel()
        changed = np.empty(flat.size, dtype=bool)
        changed[0] = True
        np.not_equal(flat[1:], flat[:-1], out=changed[1:])
        changed[::n_sig] = True
        pos = np.flatnonzero(changed)
        frames, sig_idx = np.divmod(pos, n_sig)
        return cls(frames, sig_idx, flat[pos], boxes, n, n_sig)

    def selection(self) -> np.ndarray:
        """``(S, N)`` box indices (forward-filled from the change points)."""
        fill = np.full(self.n_frames * self.n_sigmas, -1, np.int64)
        fill[self.frames * self.n_sigmas + self.sigma_idx] = np.arange(self.frames.size)
        fill = np.maximum.accumulate(fill)
        return self.box_idx[fill].reshape(self.n_frames, self.n_sigmas).T

    def chosen_boxes(self) -> np.ndarray:
        """``(S, N, 4)``."""
        return self.boxes[self.selection()]


def query_times(n_frames: int, sigmas: np.ndarray, fps: float) -> np.ndarray:
    """``(N, S)`` query times ``(i + σ) / fps``, the official formula, frame-major."""
    return (np.arange(n_frames, dtype=np.float64)[:, None] + np.asarray(sigmas, np.float64)[None, :]) / fps


def _monotone(sig: np.ndarray) -> bool:
    return bool(sig.size == 1 or (np.all(np.diff(sig) > 0) and sig[-1] - sig[0] <= 1.0))


def pair_changes(
    raw: RawSequence,
    n_frames: int,
    sigmas: np.ndarray,
    fps: float,
    use_forecasts: bool = True,
    query: np.ndarray | None = None,
) -> Pairing:
    """The e-LAE pairing of ``raw`` for every σ and ground-truth frame, as change points.

    ``query`` may pass a precomputed :func:`query_times` for at least ``n_frames`` frames.
    """
    _check(raw, n_frames)
    sig = np.asarray(sigmas, dtype=np.float64)
    n_sig = sig.size
    if query is None or query.shape[0] < n_frames or query.shape[1] != n_sig:
        query = query_times(n_frames, sig, fps)
    stamps = np.array(raw.t_done_s, dtype=np.float64)
    stamps[0] = 0.0
    keep = np.flatnonzero(raw.forecast_target < n_frames) if use_forecasts else np.zeros(0, np.int64)
    boxes = np.concatenate([raw.boxes_xywh, raw.forecast_boxes_xywh]) if keep.size else raw.boxes_xywh
    return choose(
        stamps,
        boxes,
        raw.forecast_target[keep],
        raw.forecast_t_made_s[keep],
        keep + raw.n_results,
        query[:n_frames],
        _monotone(sig),
    )


def choose(
    stamps: np.ndarray,
    boxes: np.ndarray,
    fc_row: np.ndarray,
    fc_made_s: np.ndarray,
    fc_box: np.ndarray,
    query: np.ndarray,
    monotone: bool,
) -> Pairing:
    """The pairing rule itself: for every row ``i`` of ``query`` ``(N, S)`` and column, the latest
    output ``k`` with ``stamps[k] <= query`` (``stamps`` non-decreasing, ``stamps[0]`` at most the
    first query: outputs are ``boxes[k]``), unless a forecast for row ``i`` (``fc_row``) made before
    then (``fc_made_s < query``) and no earlier than that output (``fc_made_s >= stamps[k]``: no newer
    information) exists: then the most recently made one (``boxes[fc_box]``; of equal times, the
    later listed).

    ``monotone`` says that the queries, frame-major, form one non-decreasing array; then each
    output's (and forecast's) first query at or after its time is found by one search of the few
    outputs among the queries, and only the points where a choice changes are ever materialised.
    Otherwise the direct route.
    """
    n_frames, n_sig = query.shape
    if not monotone:
        raw = np.searchsorted(stamps, query, side="right") - 1  # (N, S)
        sel = raw.copy()
        if fc_row.size:
            order = np.lexsort((fc_made_s, fc_row))
            tgt, tm, ids = fc_row[order], fc_made_s[order], fc_box[order]
            for k in range(tgt.size):  # fresher forecasts of a target come later and overwrite
                ok = (tm[k] < query[tgt[k]]) & (tm[k] >= stamps[raw[tgt[k]]])
                sel[tgt[k], ok] = ids[k]
        return Pairing.from_selection(sel.T, boxes)
    flat = query.ravel()
    total = flat.size
    first = np.searchsorted(flat, stamps, side="left")  # output k counts from query first[k] on
    cand = [np.arange(n_frames, dtype=np.int64) * n_sig, first[(first < total) & (first % n_sig != 0)]]
    fc = None
    if fc_row.size:
        order = np.lexsort((fc_made_s, fc_row))  # by target, then time made (fresher later)
        tgt, tm, ids = fc_row[order], fc_made_s[order], fc_box[order]
        # first σ index from which each forecast is available: t_made < (target + σ) / fps
        avail = np.clip(np.searchsorted(flat, tm, side="right") - tgt * n_sig, 0, n_sig)
        inside = avail < n_sig
        cand.append(tgt[inside] * n_sig + avail[inside])
        fc = (tgt * (n_sig + 1) + avail, tgt, ids, tm)
    pos = np.unique(np.concatenate(cand))
    sel = np.searchsorted(first, pos, side="right") - 1
    frames, sig_idx = np.divmod(pos, n_sig)
    if fc is not None:
        keys, tgt, ids, made = fc
        c = np.searchsorted(keys, frames * (n_sig + 1) + sig_idx, side="right") - 1
        hit = c >= 0
        hit[hit] = tgt[c[hit]] == frames[hit]
        # the forecast stands only if no output newer than it is available
        hit[hit] = made[c[hit]] >= stamps[sel[hit]]
        sel = np.where(hit, ids[np.maximum(c, 0)], sel)
    return Pairing(frames, sig_idx, sel, boxes, n_frames, n_sig)


def pair(
    raw: RawSequence, n_frames: int, sigmas: np.ndarray, fps: float, use_forecasts: bool = True
) -> np.ndarray:
    """Boxes ``(len(sigmas), n_frames, 4)`` chosen for every σ and ground-truth frame."""
    return pair_changes(raw, n_frames, sigmas, fps, use_forecasts).chosen_boxes()


def pair_loop(
    raw: RawSequence, n_frames: int, sigmas: np.ndarray, fps: float, use_forecasts: bool = True
) -> np.ndarray:
    """The straightforward per-frame loop of the same rule (reference for tests and the benchmark)."""
    _check(raw, n_frames)
    stamps = [float(v) for v in raw.t_done_s]
    stamps[0] = 0.0
    boxes = raw.boxes_xywh.tolist()
    fc: dict[int, list[tuple[float, list[float]]]] = {}
    if use_forecasts:
        for t, m, b in zip(
            raw.forecast_target.tolist(), raw.forecast_t_made_s.tolist(), raw.forecast_boxes_xywh.tolist()
        ):
            fc.setdefault(t, []).append((m, b))
    out = np.empty((len(sigmas), n_frames, 4))
    for s, sigma in enumerate(sigmas):
        ptr = 0
        for i in range(n_frames):
            t_query = (i + float(sigma)) / fps
            while ptr + 1 < len(stamps) and stamps[ptr + 1] <= t_query:
                ptr += 1
            best = None
            for m, b in fc.get(i, ()):
                if stamps[ptr] <= m < t_query and (best is None or m >= best[0]):
                    best = (m, b)
            out[s, i] = best[1] if best is not None else boxes[ptr]
    return out


# ----------------------------------------------------------------------------------------------
# A flight: the same rule, with the frames' exposure times as the clock
# ----------------------------------------------------------------------------------------------
_EPS_S = 1e-9


@dataclass(frozen=True)
class Estimate:
    """What a flight knew about one frame: the box and where it came from."""

    box: Box | None
    source: str  # "forecast" | "raw" | "init" | "none"


def _record_forecasts(r: FlightRecord) -> tuple[Forecast, ...]:
    """A record's forecasts; a record without any but with the controller's box for ``pred_frame``
    (older companion logs) counts that box as one forecast made at ``t_done_s``."""
    if r.predictions or r.pred_frame is None or r.pred_box_xywh is None:
        return r.forecasts
    return (Forecast(float(r.pred_frame), tuple(r.pred_box_xywh), r.t_done_s, r.frame_index),)  # type: ignore[arg-type]


def pair_flight(
    frames: Sequence[tuple[int, float]],
    records: Sequence[FlightRecord],
    init_box: Box | None,
    standalone: Sequence[Forecast] = (),
) -> list[Estimate]:
    """The e-LAE pairing of a flight log with σ just under one frame, in world time.

    ``frames`` are the evaluated frames, ``(frame index, exposure time s)`` in frame order. Frame
    ``i``'s estimate is what the flight knew before the next frame was exposed (for the last one,
    its time plus the median frame interval): a forecast for ``i`` (``target_frame`` rounded; of
    the records' forecasts, then the ``standalone`` ones, the latest made) wins; otherwise the
    latest output with ``t_done_s`` before that (a record without a usable box: no estimate);
    before the first output, ``init_box`` (the box the tracker was started on). A forecast without
    a usable box leaves the frame to the outputs. Forecasts without a time use their record's
    ``t_done_s``; standalone ones without a time are dropped.
    """
    n = len(frames)
    if n == 0:
        return []
    times = np.array([t for _, t in frames], dtype=np.float64)
    dt = float(np.median(np.diff(times))) if n > 1 else 1.0 / 30.0
    deadline = np.append(times[1:], times[-1] + dt)
    # "known before the deadline": t < deadline - 1 ns, i.e. t <= the float just below it
    query = np.nextafter(deadline - _EPS_S, -np.inf)[:, None]
    by_done = sorted(records, key=lambda r: (r.t_done_s, r.frame_index))
    nan4 = [math.nan] * 4
    out_boxes = [init_box.to_xywh() if init_box is not None else nan4]
    out_boxes += [r.box.to_xywh() if r.box is not None else nan4 for r in by_done]
    stamps = np.array([-np.inf] + [r.t_done_s for r in by_done], dtype=np.float64)
    rows: dict[int, list[int]] = {}
    for j, (f, _) in enumerate(frames):
        rows.setdefault(int(f), []).append(j)
    fc_row, fc_made, fc_boxes = [], [], []
    made_by = [(r.t_done_s, p) for r in records for p in _record_forecasts(r)]
    made_by += [(math.nan, p) for p in standalone]
    for done, p in made_by:
        if not math.isfinite(p.target_frame):
            continue
        made = p.t_made_s if math.isfinite(p.t_made_s) else done
        if not math.isfinite(made):
            continue
        box = p.box
        for j in rows.get(round(p.target_frame), ()):
            fc_row.append(j)
            fc_made.append(made)
            fc_boxes.append(box.to_xywh() if box is not None else nan4)
    boxes = np.array(out_boxes + fc_boxes, dtype=np.float64).reshape(-1, 4)
    n_out = len(out_boxes)
    monotone = bool(np.all(np.diff(query[:, 0]) >= 0))
    none = np.zeros(0, np.int64)
    raw_sel = choose(stamps, boxes, none, np.zeros(0), none, query, monotone).selection()[0]
    sel = raw_sel
    if fc_row:
        ids = np.arange(n_out, n_out + len(fc_row), dtype=np.int64)
        sel = choose(stamps, boxes, np.array(fc_row, np.int64), np.array(fc_made), ids, query, monotone)
        sel = sel.selection()[0]
        sel = np.where((sel >= n_out) & np.isnan(boxes[sel, 0]), raw_sel, sel)
    out = []
    for k in sel.tolist():
        if np.isnan(boxes[k, 0]):
            out.append(Estimate(None, "none"))
        else:
            source = "forecast" if k >= n_out else ("init" if k == 0 else "raw")
            out.append(Estimate(Box.from_xywh(boxes[k].tolist()), source))
    return out
