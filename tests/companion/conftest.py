"""Recorded inputs shared by the frame-source tests: a short clip and a flight log of it."""

from __future__ import annotations

import numpy as np
import pytest

from pvtpp.records.flightlog import FlightLogWriter, FlightRecord


@pytest.fixture
def video(tmp_path):
    """12 frames of 64 x 48 at 10 fps; frame i has its left 4 i + 4 columns bright."""
    import cv2

    path = tmp_path / "clip.avi"
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for i in range(12):
        img = np.zeros((48, 64, 3), np.uint8)
        img[:, : 4 * i + 4] = 200
        wr.write(img)
    wr.release()
    return path


@pytest.fixture
def replay_url(video, tmp_path):
    """A flight that processed frames 2, 5 and 9 of ``video``, captured at 1.0, 1.3 and 1.7 s."""
    log = tmp_path / "flight.jsonl"
    with FlightLogWriter(log, {"fps": 10}) as w:
        for i, t in ((2, 1.0), (5, 1.3), (9, 1.7)):
            w.write(FlightRecord(i, t, t, t + 0.05, [1, 2, 3, 4], 0.9, "ACTIVE"))
    return f"replay:{log}?video={video}"
