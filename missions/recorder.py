"""Listens to the simulator's zenoh streams: ground truth, frame headers, lockstep ticks.

Ground truth and the frame header of the same frame index are joined into one
:class:`~missions.records.FrameTruth` (target and vehicle position at exposure time) and appended
to ``ground_truth.jsonl`` in frame order. Only the frame header is decoded, never the pixels.
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion import wire
from companion.egomotion import CameraPose
from companion.target_state import project_to_image
from missions.records import FrameTruth, TruthWriter
from missions.wake import Doorbell
from pvtpp.types import Box

__all__ = ["SimRecorder"]

log = logging.getLogger(__name__)


def in_frame(gt: wire.GroundTruth, header: wire.FrameHeader) -> bool:
    """The target is seen (not OUT_OF_VIEW) or its centre is inside the image, in front of the
    camera of ``header`` (hidden behind something, not out of frame)."""
    if gt.visibility != wire.Visibility.OUT_OF_VIEW:
        return True
    pose = CameraPose.from_header(header)
    if pose is None:
        return False
    veh = (header.vehicle_north_m, header.vehicle_east_m, header.vehicle_down_m)
    h = header
    uv = project_to_image(
        gt.target_north_m, gt.target_east_m, veh, pose, h.fx_px, h.fy_px, h.cx_px, h.cy_px, gt.target_down_m
    )
    return uv is not None and 0.0 <= uv[0] <= h.width_px and 0.0 <= uv[1] <= h.height_px


def truth_from_wire(gt: wire.GroundTruth, header: wire.FrameHeader | None) -> FrameTruth:
    box = Box(gt.x_px, gt.y_px, gt.w_px, gt.h_px)
    ok = gt.visibility != wire.Visibility.OUT_OF_VIEW and box.is_valid()
    vehicle = (
        None if header is None else (header.vehicle_north_m, header.vehicle_east_m, header.vehicle_down_m)
    )
    return FrameTruth(
        frame_index=int(gt.frame_index),
        t_s=gt.t_capture_ns / 1e9,
        box=box if ok else None,
        visibility=wire.Visibility(gt.visibility).name,
        visible_fraction=float(gt.visible_fraction) if math.isfinite(gt.visible_fraction) else 0.0,
        target_ned_m=(gt.target_north_m, gt.target_east_m, gt.target_down_m),
        vehicle_ned_m=vehicle,
        image_wh_px=None if header is None else (header.width_px, header.height_px),
        in_frame=None if header is None else in_frame(gt, header),
    )


@dataclass(frozen=True)
class TickSeen:
    tick_index: int
    t_ns: int


class SimRecorder:
    """Subscribes on an open zenoh session; thread-safe accessors for the runner's loop."""

    def __init__(
        self,
        session: Any,
        out_path: Path,
        namespace: str = wire.DEFAULT_NAMESPACE,
        video_path: Path | None = None,
        fps: float = 30.0,
    ) -> None:
        self.keys = wire.keys(namespace)
        self._video_path = video_path
        self._video = None  # cv2.VideoWriter, opened on the first frame
        self._fps = fps
        self.video_frames: list[int] = []  # frame index of each video frame, in order
        self._lock = threading.Lock()
        self._writer = TruthWriter(out_path)
        self._gt: dict[int, wire.GroundTruth] = {}
        self._hdr: dict[int, wire.FrameHeader] = {}
        self._next_write: int | None = None
        self.latest: FrameTruth | None = None
        self.latest_header: wire.FrameHeader | None = None
        self.tick: TickSeen | None = None
        self.n_ground_truth = 0
        self._gt_times_ns: list[int] = []
        self._joined: list[FrameTruth] = []  # written frames, in order
        self.errors: list[str] = []
        #: rung after each ground truth and frame header is stored (the ground station waits on it)
        self.doorbell = Doorbell()
        self._subs = [
            session.declare_subscriber(self.keys.ground_truth, self._on_gt),
            session.declare_subscriber(self.keys.frames, self._on_frame),
        ]

    # zenoh callbacks (zenoh's threads) ---------------------------------------------------------
    def _on_gt(self, sample: Any) -> None:
        try:
            gt = wire.GroundTruth.unpack(sample.payload.to_bytes())
        except wire.WireError as exc:
            self._error(f"ground truth: {exc}")
            return
        with self._lock:
            self._gt[gt.frame_index] = gt
            self._gt_times_ns.append(gt.t_capture_ns)
            self.n_ground_truth += 1
            self._flush_locked(final=False)
        self.doorbell.ring()

    def _on_frame(self, sample: Any) -> None:
        data = sample.payload.to_bytes()
        try:
            hdr = wire.FrameHeader.unpack(data[: wire.FrameHeader.packed_size()])
        except wire.WireError as exc:
            self._error(f"frame header: {exc}")
            return
        if self._video_path is not None:
            self._write_video(data)
        with self._lock:
            self._hdr[hdr.frame_index] = hdr
            self.latest_header = hdr
            self._flush_locked(final=False)
        self.doorbell.ring()

    def _write_video(self, data: bytes) -> None:
        import cv2

        try:
            hdr, img = wire.decode_frame(data)
        except wire.WireError as exc:
            self._error(f"frame for the video: {exc}")
            return
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        if self._video is None:
            h, w = img.shape[:2]
            self._video = cv2.VideoWriter(
                str(self._video_path), cv2.VideoWriter_fourcc(*"mp4v"), self._fps, (w, h)
            )
        self._video.write(img)
        self.video_frames.append(hdr.frame_index)

    def note_tick(self, tick_index: int, t_ns: int) -> None:
        with self._lock:
            self.tick = TickSeen(tick_index, t_ns)

    def count_frames(self, after_ns: int, upto_ns: int) -> int:
        """How many frames (ground truth joined with its header) exposed in ``(after_ns, upto_ns]`` arrived."""
        lo, hi = after_ns / 1e9, upto_ns / 1e9
        with self._lock:
            n = 0
            for t in reversed(self._joined):
                if t.t_s <= lo:
                    break
                if t.t_s <= hi:
                    n += 1
            return n

    def truth_at(self, t_ns: int) -> FrameTruth | None:
        """The newest frame exposed at or before ``t_ns``."""
        t = t_ns / 1e9
        with self._lock:
            for ft in reversed(self._joined):
                if ft.t_s <= t:
                    return ft
            return None

    def _error(self, text: str) -> None:
        log.error("%s", text)
        with self._lock:
            self.errors.append(text)

    # joining -----------------------------------------------------------------------------------
    def _flush_locked(self, final: bool) -> None:
        """Write joined frames in index order; a ground truth waits for its header unless final."""
        while self._gt:
            idx = min(self._gt)
            # a ground truth waits for its header, unless later headers show it will not come
            if idx not in self._hdr and not final and (not self._hdr or max(self._hdr) <= idx):
                return
            gt = self._gt.pop(idx)
            truth = truth_from_wire(gt, self._hdr.get(idx))
            for k in [k for k in self._hdr if k <= idx]:
                del self._hdr[k]
            self._writer.write(truth)
            self._joined.append(truth)
            self.latest = truth

    # accessors for the runner -------------------------------------------------------------------
    def sim_time_s(self) -> float:
        with self._lock:
            t = -math.inf
            if self.tick is not None:
                t = self.tick.t_ns / 1e9
            if self.latest_header is not None:
                t = max(t, self.latest_header.t_capture_ns / 1e9)
            return t

    def snapshot(self) -> tuple[FrameTruth | None, wire.FrameHeader | None, TickSeen | None]:
        with self._lock:
            return self.latest, self.latest_header, self.tick

    def close(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except Exception as exc:
                log.debug("undeclare: %s", exc)
        with self._lock:
            self._flush_locked(final=True)
            self._writer.close()
            if self._video is not None:
                self._video.release()
                self._video = None
        self.doorbell.close()
