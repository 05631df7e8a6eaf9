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

import numpy as np

from pvtpp.bench.rawio import RawFormatError, RawSequence

__all__ = ["default_sigmas", "pair", "pair_loop", "parse_sigmas"]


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


def pair(
    raw: RawSequence, n_frames: int, sigmas: np.ndarray, fps: float, use_forecasts: bool = True
) -> np.ndarray:
    """Boxes ``(len(sigmas), n_frames, 4)`` chosen for every σ and ground-truth frame."""
    _check(raw, n_frames)
    sig = np.asarray(sigmas, dtype=np.float64)
    stamps = np.array(raw.t_done_s, dtype=np.float64)
    stamps[0] = 0.0
    query = (np.arange(n_frames, dtype=np.float64)[None, :] + sig[:, None]) / fps  # (S, N)
    j = np.searchsorted(stamps, query, side="right") - 1
    out = raw.boxes_xywh[j]  # (S, N, 4)
    if use_forecasts and raw.has_forecasts:
        tgt = raw.forecast_target
        keep = tgt < n_frames
        tgt, tm, fb = tgt[keep], raw.forecast_t_made_s[keep], raw.forecast_boxes_xywh[keep]
        if tgt.size:
            order = np.lexsort((tm, tgt))
            tgt, tm, fb = tgt[order], tm[order], fb[order]
            targets, starts = np.unique(tgt, return_index=True)
            ends = np.append(starts[1:], tgt.size)
            avail = tm[None, :] <= (tgt[None, :] + sig[:, None]) / fps  # (S, K)
            csum = np.concatenate([np.zeros((sig.size, 1), np.int64), np.cumsum(avail, axis=1)], axis=1)
            count = csum[:, ends] - csum[:, starts]  # (S, G); available forecasts form a prefix per target
            s_idx, g_idx = np.nonzero(count > 0)
            out = out.copy()
            out[s_idx, targets[g_idx]] = fb[starts[g_idx] + count[s_idx, g_idx] - 1]
    return out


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
