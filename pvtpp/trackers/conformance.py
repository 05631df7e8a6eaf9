"""The tracker contract as an importable check (Gymnasium's ``check_env`` style).

:func:`check_tracker` runs a tracker (a registry id, a factory, or an instance) over a short
sequence and raises :class:`ConformanceError` naming the first breach of the
:class:`~pvtpp.trackers.base.Tracker` contract: every ``track`` returns a :class:`TrackerOutput`
with a valid box that overlaps the image and a finite score; the declared capabilities hold
(``provides_features`` gives 7x7 template and 31x31 search features of one channel count, else
``features()`` is None; ``needs_frame_index`` trackers are told each frame's index); frames are
not modified; a fresh tracker on the same input gives the same outputs when ``deterministic``
(closely similar boxes, mean IoU > 0.5, when not). The tests run it over every registered id;
a plug-in author can run it on their own tracker.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from pvtpp.trackers.base import Tracker
from pvtpp.types import Box, TrackerOutput

__all__ = ["ConformanceError", "check_tracker", "default_sequence"]


class ConformanceError(AssertionError):
    """A tracker (or predictor) that breaks its contract; the message says where."""


def _require(ok: bool, what: str) -> None:
    if not ok:
        raise ConformanceError(what)


def default_sequence(seed: int = 21, n_frames: int = 8) -> tuple[list[np.ndarray], list[Box]]:
    """A short seeded aerial sequence: (frames, ground-truth boxes)."""
    from pvtpp.data.aerial import AerialConfig, generate_sequence

    seq = generate_sequence(seed, AerialConfig(n_frames=n_frames))
    return list(seq.frames), list(seq.boxes)


def _factory(tracker: str | Callable[[], Tracker], boxes: Sequence[Box]) -> Callable[[], Tracker]:
    if not isinstance(tracker, str):
        return tracker
    from pvtpp.trackers import load_tracker, tracker_class

    cls = tracker_class(tracker)
    kw: dict[str, Any] = {}
    if cls is not None and cls.needs_ground_truth:
        kw["ground_truth"] = np.array([b.to_xywh() for b in boxes])

    def build() -> Tracker:
        import torch

        with torch.random.fork_rng():
            torch.manual_seed(0)  # untrained pysot ids (no checkpoint) are randomly initialised
            return load_tracker(tracker, **kw)

    return build


def _run(tracker: Tracker, frames: Sequence[np.ndarray], boxes: Sequence[Box]) -> list[Any]:
    if tracker.needs_frame_index:
        tracker.set_frame_index(0)
    tracker.init(frames[0], boxes[0])
    outs = []
    for i, frame in enumerate(frames[1:], start=1):
        if tracker.needs_frame_index:
            tracker.set_frame_index(i)
        outs.append(tracker.track(frame))
    return outs


def check_tracker(
    tracker: str | Tracker | Callable[[], Tracker],
    frames: Sequence[np.ndarray] | None = None,
    boxes: Sequence[Box] | None = None,
) -> None:
    """Check the tracker contract; raise :class:`ConformanceError` at the first breach.

    ``tracker``: a registry id or a factory (the determinism check builds a second one), or an
    instance (checked without the determinism check). ``frames`` / ``boxes``: the sequence (default
    :func:`default_sequence`); ``boxes[0]`` initialises the tracker. Trackers the installed
    libraries lack raise their own error (OpenCV contrib: ``TrackerUnavailableError``).
    """
    if frames is None or boxes is None:
        frames, boxes = default_sequence()
    if isinstance(tracker, Tracker):
        first, build = tracker, None
    else:
        build = _factory(tracker, boxes)
        first = build()
    name = tracker if isinstance(tracker, str) else type(first).__name__
    _require(isinstance(first, Tracker), f"{name}: built a {type(first).__name__}, not a Tracker")
    h, w = frames[0].shape[:2]
    copies = [f.copy() for f in frames]
    outs = _run(first, frames, boxes)
    _require(all(np.array_equal(a, b) for a, b in zip(copies, frames)), f"{name}: modified its frames")
    _require(len(outs) == len(frames) - 1, f"{name}: {len(outs)} outputs for {len(frames) - 1} frames")
    for i, out in enumerate(outs, start=1):
        _require(
            isinstance(out, TrackerOutput), f"{name}: frame {i}: {type(out).__name__}, not a TrackerOutput"
        )
        b = out.box
        _require(b.is_valid(), f"{name}: frame {i}: invalid box {b}")
        _require(math.isfinite(out.score), f"{name}: frame {i}: score {out.score} is not finite")
        # sane bounds: the box overlaps the image and is not larger than twice the image
        _require(
            -b.w_px < b.x_px < w and -b.h_px < b.y_px < h, f"{name}: frame {i}: box {b} is outside the image"
        )
        _require(
            b.w_px <= 2 * w and b.h_px <= 2 * h, f"{name}: frame {i}: box {b} is larger than twice the image"
        )
    feats = first.features()
    if first.provides_features:
        _require(feats is not None, f"{name}: provides_features but features() is None")
        _require(
            tuple(feats.template.shape)[-2:] == (7, 7) and tuple(feats.search.shape)[-2:] == (31, 31),
            f"{name}: feature shapes {tuple(feats.template.shape)} / {tuple(feats.search.shape)}",
        )
        _require(
            feats.template.shape[1] == feats.search.shape[1], f"{name}: template and search channels differ"
        )
    else:
        _require(feats is None, f"{name}: features() without provides_features")
    if build is None:
        return
    if first.deterministic:
        again = _run(build(), frames, boxes)
        _require([o.box for o in again] == [o.box for o in outs], f"{name}: deterministic, but boxes differ")
        _require(
            [o.score for o in again] == [o.score for o in outs], f"{name}: deterministic, but scores differ"
        )
    else:  # declared non-deterministic (OpenCV MIL): a re-run must still agree closely
        # MIL's own random samples make a single re-run disagree now and then (on the default
        # sequence 8 % of 150 pairs were at most 0.5, the lowest 0.29): up to three re-runs, so
        # that only a tracker whose runs do not agree at all fails
        best = 0.0
        for _ in range(3):
            again = _run(build(), frames, boxes)
            best = max(best, float(np.mean([a.box.iou(o.box) for a, o in zip(again, outs)])))
            if best > 0.5:
                break
        _require(best > 0.5, f"{name}: three re-runs agree with a mean IoU of at most {best:.2f}")
