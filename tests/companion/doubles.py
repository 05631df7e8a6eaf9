"""Small deterministic test doubles: a synthetic camera, a blob tracker, a constant-velocity predictor.

The real trackers and predictors live in other packages; these stand in for them so the
companion's own behaviour is tested in isolation. A fake autopilot and a GCS use real pymavlink
endpoints on loopback.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Sequence

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from companion.mavlink_ids import COMPONENT_AUTOPILOT, MAV_RESULT_ACCEPTED
from companion.sources.base import FrameSource, RawFrame
from companion.wire import CameraIntrinsics, FrameEncoding, FrameHeader
from pvtpp.clock import Clock
from pvtpp.geo import geodetic_from_ne
from pvtpp.predictors.base import Predictor
from pvtpp.trackers.base import Tracker
from pvtpp.types import Box, Prediction, PredictionSource, TrackerOutput, TrackResult

W, H = 320, 240


def target_center(t_s: float) -> tuple[float, float]:
    """The synthetic target's centre (px) at time t: a slow horizontal sweep."""
    return 100.0 + 60.0 * t_s, 120.0 + 10.0 * math.sin(t_s)


class SyntheticCamera(FrameSource):
    """A dark image with a bright 24x24 square at :func:`target_center`; frame i at i / fps."""

    live = False

    def __init__(self, clock: Clock, fps: float = 30.0, size: int = 24, bad_frames: dict | None = None):
        super().__init__()
        self.clock, self.fps, self.size = clock, fps, size
        self._next = 0
        self.bad_frames = bad_frames or {}  # frame index -> image to send instead
        self.paused = False  # a camera that stopped delivering: frames due meanwhile are lost

    def image_at(self, t_s: float) -> np.ndarray:
        img = np.full((H, W, 3), 20, np.uint8)
        cx, cy = target_center(t_s)
        s = self.size // 2
        x0, y0 = round(cx) - s, round(cy) - s
        img[max(y0, 0) : max(y0 + self.size, 0), max(x0, 0) : max(x0 + self.size, 0)] = 230
        return img

    def _poll_raw(self):
        now = self.clock.now_s()
        out = []
        if self.paused:
            self._next = max(self._next, math.floor(now * self.fps + 1e-9) + 1)
            return out
        while self._next / self.fps <= now + 1e-9:
            t = self._next / self.fps
            img = self.bad_frames.get(self._next, None)
            out.append(RawFrame(self._next, t, self.image_at(t) if img is None else img))
            self._next += 1
        return out

    def true_box(self, t_s: float) -> Box:
        cx, cy = target_center(t_s)
        return Box.from_center((round(cx), round(cy), self.size, self.size))


class BlobTracker(Tracker):
    """Bounding box of the bright pixels near the previous box (deterministic, no learning)."""

    name = "test-blob"

    def __init__(self, nan_after_init: bool = False, checkpoint=None) -> None:
        self.nan_after_init = nan_after_init
        self.box: Box | None = None
        self.n_track = 0

    def init(self, frame, box):
        self.box = box

    def track(self, frame):
        self.n_track += 1
        if self.nan_after_init:
            return TrackerOutput(Box(math.nan, math.nan, math.nan, math.nan), math.nan)
        b = self.box
        m = 40
        x0, y0 = max(int(b.x_px) - m, 0), max(int(b.y_px) - m, 0)
        x1, y1 = int(b.x_px + b.w_px) + m, int(b.y_px + b.h_px) + m
        win = frame[y0:y1, x0:x1, 0] > 128
        ys, xs = np.nonzero(win)
        if xs.size == 0:
            return TrackerOutput(b, 0.0)
        self.box = Box.from_corners((x0 + xs.min(), y0 + ys.min(), x0 + xs.max() + 1, y0 + ys.max() + 1))
        return TrackerOutput(self.box, 1.0)


class ConstantVelocityPredictor(Predictor):
    """Extrapolates the box centre linearly from the last two results (by frame index)."""

    name = "test-cv"

    def reset(self, init_box, frame_index=0, image_size_px=None):
        self.hist = [(float(frame_index), init_box)]
        self.n_updates = 0
        self.return_nan = getattr(self, "return_nan", False)

    def update(self, result: TrackResult, features=None):
        self.n_updates += 1
        assert result.box.is_finite(), "a non-finite box reached the predictor"
        self.hist = [*self.hist[-1:], (float(result.frame_index), result.box)]

    def predict(self, target_frames: Sequence[float]):
        (f0, b0), (f1, b1) = (
            (self.hist[0], self.hist[-1]) if len(self.hist) > 1 else (self.hist[0], self.hist[0])
        )
        out = []
        for tf in target_frames:
            if self.return_nan:
                box = Box(math.nan, 0, 10, 10)
            elif f1 > f0:
                k = (tf - f1) / (f1 - f0)
                box = Box.from_center(
                    (
                        b1.cx_px + k * (b1.cx_px - b0.cx_px),
                        b1.cy_px + k * (b1.cy_px - b0.cy_px),
                        b1.w_px,
                        b1.h_px,
                    )
                )
            else:
                box = b1
            out.append(Prediction(tf, box, PredictionSource.PREDICTOR, int(f1)))
        return out


def drain(conn, types: Sequence[str] | None = None) -> list:
    """Everything that arrived on a pymavlink connection (non-blocking), BAD_DATA excluded."""
    out = []
    while True:
        m = conn.recv_match(blocking=False)
        if m is None:
            return out
        if m.get_type() == "BAD_DATA":
            continue
        if types is None or m.get_type() in types:
            out.append(m)


class FakeAutopilot:
    """A PX4-like autopilot on loopback: heartbeats from comp 1, records what it receives."""

    def __init__(self, port: int, autopilot: str = "px4") -> None:
        from pymavlink import mavutil

        self.m = mavutil.mavlink
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=1, source_component=COMPONENT_AUTOPILOT
        )
        self.autopilot = (
            self.m.MAV_AUTOPILOT_PX4 if autopilot == "px4" else self.m.MAV_AUTOPILOT_ARDUPILOTMEGA
        )
        self.custom_mode = 0
        self.received: list[tuple[float, object]] = []
        self.heartbeats_on = True
        self.north_m = self.east_m = 0.0  # where telemetry says the vehicle is (local NED)

    def heartbeat(self) -> None:
        if self.heartbeats_on:
            self.conn.mav.heartbeat_send(
                self.m.MAV_TYPE_QUADROTOR,
                self.autopilot,
                self.m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                self.custom_mode,
                4,
            )

    #: the local origin: 47.0 N, 8.0 E, 400 m AMSL
    ORIGIN_LAT_DEG, ORIGIN_LON_DEG = 47.0, 8.0

    @classmethod
    def latlon(cls, north_m: float, east_m: float) -> tuple[float, float]:
        return geodetic_from_ne(cls.ORIGIN_LAT_DEG, cls.ORIGIN_LON_DEG, north_m, east_m)

    def telemetry(self, down_m: float = -20.0) -> None:
        n, e = self.north_m, self.east_m
        self.conn.mav.local_position_ned_send(0, n, e, down_m, 0.0, 0.0, 0.0)
        self.conn.mav.attitude_send(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        lat, lon = self.latlon(n, e)
        self.conn.mav.global_position_int_send(
            0,
            round(lat * 1e7),
            round(lon * 1e7),
            round((400 - down_m) * 1000),
            round(-down_m * 1000),
            0,
            0,
            0,
            0,
        )

    def home_position(self, north_m: float, east_m: float, *, local_xy: bool = True) -> None:
        """HOME_POSITION at (north, east) of the origin; ``local_xy=False``: x = y = 0 (ArduPilot)."""
        lat, lon = self.latlon(north_m, east_m)
        x, y = (north_m, east_m) if local_xy else (0.0, 0.0)
        self.conn.mav.home_position_send(
            round(lat * 1e7), round(lon * 1e7), 400_000, x, y, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0
        )

    def pump(self, t_s: float) -> list:
        msgs = drain(self.conn)
        for m in msgs:
            self.received.append((t_s, m))
            if m.get_type() == "COMMAND_LONG" and m.command == self.m.MAV_CMD_DO_SET_MODE:
                self.custom_mode = (
                    int(m.param2) << 16 if self.autopilot == self.m.MAV_AUTOPILOT_PX4 else int(m.param2)
                )
                self.conn.mav.command_ack_send(m.command, MAV_RESULT_ACCEPTED)
        return msgs

    def of_type(self, mtype: str) -> list[tuple[float, object]]:
        return [(t, m) for t, m in self.received if m.get_type() == mtype]

    def close(self) -> None:
        self.conn.close()


def settle(seconds: float = 0.002) -> None:
    """Give loopback UDP a moment (wall time) between steps."""
    time.sleep(seconds)


def matched_publisher(session, key: str, timeout_s: float = 5.0):
    """A zenoh publisher on ``key``, returned once a subscriber matches it (the wall-time deadline
    only guards a stall: without a match, the test's own wait for the frames fails)."""
    pub = session.declare_publisher(key)
    deadline = time.monotonic() + timeout_s
    while not pub.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.02)
    return pub


@contextlib.contextmanager
def zenoh_camera(port: int, clock: Clock, **source_kwargs):
    """A zenoh frame source (``open_source``) and a publisher of its frame key, on loopback ``port``:
    yields ``(source, publisher)``; both sessions are closed after."""
    import zenoh

    from companion.sources import open_source
    from companion.wire import keys, zenoh_config

    pub_session = zenoh.open(zenoh_config(listen=[f"tcp/127.0.0.1:{port}"]))
    try:
        src = open_source(f"zenoh://127.0.0.1:{port}", clock, **source_kwargs)
        try:
            yield src, matched_publisher(pub_session, keys().frames)
        finally:
            src.close()
    finally:
        pub_session.close()


def frame_header(i: int, w: int = 64, h: int = 48, enc: FrameEncoding = FrameEncoding.BGR8) -> FrameHeader:
    """Frame ``i`` of a 30 fps camera: 50 px focal length, gimbal 30 deg down, 20 m up."""
    intr = CameraIntrinsics(w, h, 50.0, 50.0, w / 2, h / 2)
    return FrameHeader.at_pose(i, i * 33_333_333, enc, intr, (0, -30.0, 5.0), (0, 0, 0), (1, 2, -20))


def udp_sim_server(port: int, **serve: object):
    """flight-sim's server in real time, its MAVLink sent to ``udpin:127.0.0.1:PORT`` and its
    zenoh on ``PORT + 1``, no camera (``serve``: more ServeConfig fields); not yet running."""
    from flight_sim.serve import ServeConfig, SimServer

    return SimServer(
        ServeConfig(
            scenario="follow-car-v0",
            mavlink=(f"udpout:127.0.0.1:{port}",),
            camera=False,
            zenoh_listen=(f"tcp/127.0.0.1:{port + 1}",),
            duration_s=60,
            **serve,
        )
    )
