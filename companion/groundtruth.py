"""Simulation ground truth: the flight log's live CLE, and the ``gt-noise`` oracle tracker's input.

The logger reads it for every record; a real tracker never sees it. Only a tracker that declares
``needs_ground_truth`` (the ``gt-noise`` oracle) is built with :meth:`GroundTruthFeed.box` as its
ground truth (:mod:`companion.factory`). In lockstep the driver waits for each frame's ground truth
before the tick is handled (the simulator publishes it before the frame), so the box of the frame
being tracked is always there; in real time :meth:`box` waits a little for it.
"""

from __future__ import annotations

import collections
import logging
import threading
from typing import Any

from companion.wire import GroundTruth, Visibility, WireError, keys
from pvtpp.types import Box

log = logging.getLogger(__name__)


class GroundTruthFeed:
    """Keeps the latest ``capacity`` GroundTruth messages by frame index (zenoh subscriber)."""

    def __init__(self, session: Any, key: str | None = None, capacity: int = 4096) -> None:
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self._by_frame: collections.OrderedDict[int, GroundTruth] = collections.OrderedDict()
        self.capacity = capacity
        self.n_bad = 0
        self.n_received = 0
        self._sub = session.declare_subscriber(key or keys().ground_truth, self._on_sample)

    def _on_sample(self, sample: Any) -> None:
        try:
            gt = GroundTruth.unpack(sample.payload.to_bytes())
        except WireError as exc:
            self.n_bad += 1
            if self.n_bad <= 3:
                log.warning("ground truth payload skipped: %s", exc)
            return
        self.add(gt)

    def add(self, gt: GroundTruth) -> None:
        with self._cv:
            self.n_received += 1
            self._by_frame[gt.frame_index] = gt
            while len(self._by_frame) > self.capacity:
                self._by_frame.popitem(last=False)
            self._cv.notify_all()

    def wait_received(self, n: int, timeout_s: float) -> bool:
        """Block (wall time) until ``n`` messages arrived in all (lockstep: one per frame)."""
        with self._cv:
            return self._cv.wait_for(lambda: self.n_received >= n, timeout=timeout_s)

    def box_xywh(self, frame_index: int | float | None) -> list[float] | None:
        """The ground-truth box of a frame (nearest integer index), None if unknown or out of view."""
        if frame_index is None:
            return None
        with self._lock:
            gt = self._by_frame.get(round(frame_index))
        if gt is None or gt.visibility == Visibility.OUT_OF_VIEW:
            return None
        vals = [gt.x_px, gt.y_px, gt.w_px, gt.h_px]
        return vals if all(v == v for v in vals) else None

    def box(self, frame_index: int, wait_s: float = 0.0) -> Box | None:
        """The ground-truth box of frame ``frame_index`` (None: out of view or unknown), waiting up
        to ``wait_s`` (wall time) for it unless a later frame's ground truth already arrived."""
        f = int(frame_index)
        if wait_s > 0.0:
            with self._cv:
                self._cv.wait_for(
                    lambda: (
                        f in self._by_frame or (bool(self._by_frame) and next(reversed(self._by_frame)) > f)
                    ),
                    timeout=wait_s,
                )
        xywh = self.box_xywh(f)
        return None if xywh is None else Box.from_xywh(xywh)

    def close(self) -> None:
        self._sub.undeclare()
