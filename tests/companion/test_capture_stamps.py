"""OpenCV captures stamped with their buffer times (``CAP_PROP_POS_MSEC``), with a fake capture
whose frames arrive with jitter on a virtual clock."""

from __future__ import annotations

import queue

import cv2
import numpy as np
import pytest

from companion.sources import open_source
from companion.sources.capture import LiveCaptureSource
from companion.sources.stamps import ArrivalStamp, BufferStamp
from pvtpp.clock import VirtualClock

#: buffer times of 30 fps frames (s, the capture's clock) and how late each arrived (s)
BUFFER_S = [100.0 + i / 30 for i in range(8)]
LATE_S = [0.012, 0.004, 0.019, 0.004, 0.031, 0.008, 0.004, 0.015]


class FakeCapture:
    """Releases one frame per :meth:`feed`: the clock set to its arrival, POS_MSEC its buffer time
    (``None``: 0, what V4L2 reports before its first buffer)."""

    def __init__(self, clock: VirtualClock) -> None:
        self.clock = clock
        self.frames: queue.Queue = queue.Queue()
        self.taken: queue.Queue = queue.Queue()
        self.pos_msec = 0.0

    def feed(self, arrival_s: float, buffer_s: float | None) -> None:
        self.frames.put((arrival_s, buffer_s))
        self.taken.get(timeout=5)  # the grab thread has stamped it

    def isOpened(self):
        return True

    def read(self):
        item = self.frames.get()
        if item is None:
            return False, None
        arrival_s, buffer_s = item
        self.clock.set_s(arrival_s)
        self.pos_msec = 0.0 if buffer_s is None else buffer_s * 1000.0
        self.taken.put(True)
        return True, np.zeros((4, 4, 3), np.uint8)

    def get(self, prop):
        assert prop == cv2.CAP_PROP_POS_MSEC
        return self.pos_msec

    def release(self):
        self.frames.put(None)


def _stamps(monkeypatch, stamp: str, buffers) -> list[float]:
    clock = VirtualClock()
    cap = FakeCapture(clock)
    monkeypatch.setattr(LiveCaptureSource, "_open", lambda self: cap)
    src = open_source("device:0", clock, exposure=ArrivalStamp(0.010, 0.002), stamp=stamp)
    try:
        for b, late in zip(buffers, LATE_S):
            cap.feed((b or BUFFER_S[0]) + 5.0 + late, b)  # the capture's clock is 5 s behind ours
        frames = src.poll()
        assert src.stamp_kind == ("arrival" if stamp == "arrival" else f"buffer-{stamp}")
        return [f.t_capture_s for f in frames]
    finally:
        cap.frames.put(None)  # a failed read ends the grab thread
        src.close()


def test_synced_buffer_times_keep_the_grab_jitter_out_of_the_stamps(monkeypatch):
    synced = _stamps(monkeypatch, "synced", BUFFER_S)
    arrival = _stamps(monkeypatch, "arrival", BUFFER_S)
    assert arrival == pytest.approx([b + 5.0 + late - 0.010 for b, late in zip(BUFFER_S, LATE_S)])
    # synced: buffer time + the smallest arrival - buffer seen so far (4 ms from the 2nd frame on), less the delay
    expected = [b + 5.0 + min(LATE_S[: i + 1]) - 0.010 for i, b in enumerate(BUFFER_S)]
    assert synced == pytest.approx(expected, abs=1e-9)
    assert np.diff(synced[1:]) == pytest.approx(1 / 30, abs=1e-9)  # the frames' own spacing
    assert np.ptp(np.diff(arrival)) > 0.02  # which the arrivals do not keep


def test_sender_buffer_times_are_the_stamps_and_a_frame_without_one_falls_back(monkeypatch):
    buffers = [None, *BUFFER_S[1:]]  # V4L2 says 0 before its first buffer
    sender = _stamps(monkeypatch, "sender", buffers)
    assert sender[0] == pytest.approx(BUFFER_S[0] + 5.0 + LATE_S[0] - 0.010)  # at arrival
    assert sender[1:] == pytest.approx([b - 0.010 for b in BUFFER_S[1:]], abs=1e-9)


def test_buffer_stamps_count_fallbacks_restart_and_report_the_jitter():
    b = BufferStamp(ArrivalStamp(0.0, 0.0), "synced", window=4)
    assert b.arrival_jitter_s() is None
    assert b.stamp(10.0, None) == 10.0 and b.stamp(10.1, float("nan")) == 10.1
    assert b.stamp(10.2, 1.0) == pytest.approx(10.2)
    assert b.stamp(10.3, 1.0) == 10.3  # the same buffer time again: at arrival
    assert b.stamp(10.45, 1.2) == pytest.approx(10.4)  # 1.2 + the smallest lag (9.2)
    assert b.arrival_jitter_s() == pytest.approx(0.05)
    assert (b.n_buffer, b.n_arrival) == (2, 3)
    assert b.stamp(11.0, 0.1) == pytest.approx(11.0)  # the capture's clock restarted: synced again
    with pytest.raises(ValueError, match="synced"):
        BufferStamp(ArrivalStamp(), "arrival")
