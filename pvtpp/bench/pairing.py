"""e-LAE pairing: which output counts for each ground-truth frame under a permitted latency σ.

For σ in ``sigmas`` (frame intervals; default 0, 0.02, ..., 1.0) and every ground-truth frame
``i``, the result is the latest tracker output whose timestamp (``t_done_s``) is at most
``(i + σ) / fps``; the first output's timestamp counts as 0, so frames before the first real output
get the init box (the official ``rt_eva_new.py`` rule). A forecast made for frame ``i`` and available
by ``(i + σ) / fps`` (``t_made_s`` at most that) wins over the latest raw output; of several, the
most recently made one. The official code applies forecasts only at σ = 0 (``rt_eva_pre.py``); here
they apply at every σ.

Everything is vectorised over frames and σ (one ``searchsorted`` per video for the raw outputs, a
cumulative count per target frame for the forecasts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pvtpp.records.raw import RawFormatError, RawSequence

__all__ = ["Pairing", "default_sigmas", "pair", "pair_changes", "pair_loop", "parse_sigmas", "query_times"]


def _grid(start: float, stop: float, step: float) -> np.ndarray:
    if not step > 0:
        raise ValueError(f"σ step must be > 0, got {step}")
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

    With σ ascending and spanning at most one frame interval the query times, frame-major, form
    one non-decreasing array; then each output's (and forecast's) first query at or after its time
    is found by one search of the few outputs among the queries, and only the points where a
    choice changes are ever materialised. Other σ lists take the direct route. ``query`` may pass
    a precomputed :func:`query_times` for at least ``n_frames`` frames.
    """
    _check(raw, n_frames)
    sig = np.asarray(sigmas, dtype=np.float64)
    n_sig = sig.size
    if query is None or query.shape[0] < n_frames or query.shape[1] != n_sig:
        query = query_times(n_frames, sig, fps)
    if not _monotone(sig):
        return _pair_direct(raw, n_frames, query[:n_frames], use_forecasts)
    flat = query[:n_frames].ravel()
    total = flat.size
    stamps = np.array(raw.t_done_s, dtype=np.float64)
    stamps[0] = 0.0
    first = np.searchsorted(flat, stamps, side="left")  # output k counts from query first[k] on
    cand = [np.arange(n_frames, dtype=np.int64) * n_sig, first[(first < total) & (first % n_sig != 0)]]
    boxes = raw.boxes_xywh
    fc = None
    keep = np.flatnonzero(raw.forecast_target < n_frames) if use_forecasts else np.zeros(0, np.int64)
    if keep.size:
        boxes = np.concatenate([raw.boxes_xywh, raw.forecast_boxes_xywh])
        tgt, tm = raw.forecast_target[keep], raw.forecast_t_made_s[keep]
        order = np.lexsort((tm, tgt))  # by target, then time made (fresher later)
        tgt, tm, ids = tgt[order], tm[order], keep[order] + raw.n_results
        # first σ index from which each forecast is available: t_made <= (target + σ) / fps
        avail = np.clip(np.searchsorted(flat, tm, side="left") - tgt * n_sig, 0, n_sig)
        inside = avail < n_sig
        cand.append(tgt[inside] * n_sig + avail[inside])
        fc = (tgt * (n_sig + 1) + avail, tgt, ids)
    pos = np.unique(np.concatenate(cand))
    sel = np.searchsorted(first, pos, side="right") - 1
    frames, sig_idx = np.divmod(pos, n_sig)
    if fc is not None:
        keys, tgt, ids = fc
        c = np.searchsorted(keys, frames * (n_sig + 1) + sig_idx, side="right") - 1
        hit = c >= 0
        hit[hit] = tgt[c[hit]] == frames[hit]
        sel = np.where(hit, ids[np.maximum(c, 0)], sel)
    return Pairing(frames, sig_idx, sel, boxes, n_frames, n_sig)


def _pair_direct(raw: RawSequence, n_frames: int, query: np.ndarray, use_forecasts: bool) -> Pairing:
    stamps = np.array(raw.t_done_s, dtype=np.float64)
    stamps[0] = 0.0
    sel = np.searchsorted(stamps, query, side="right") - 1  # (N, S)
    boxes = raw.boxes_xywh
    keep = np.flatnonzero(raw.forecast_target < n_frames) if use_forecasts else np.zeros(0, np.int64)
    if keep.size:
        boxes = np.concatenate([raw.boxes_xywh, raw.forecast_boxes_xywh])
        tgt, tm = raw.forecast_target[keep], raw.forecast_t_made_s[keep]
        order = np.lexsort((tm, tgt))
        tgt, tm, ids = tgt[order], tm[order], keep[order] + raw.n_results
        for k in range(tgt.size):  # fresher forecasts of a target come later and overwrite
            ok = tm[k] <= query[tgt[k]]
            sel[tgt[k], ok] = ids[k]
    return Pairing.from_selection(sel.T, boxes)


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
                if m <= t_query and (best is None or m >= best[0]):
                    best = (m, b)
            out[s, i] = best[1] if best is not None else boxes[ptr]
    return out
