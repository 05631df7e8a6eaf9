"""OpenCV ``VideoCapture`` sources: a video file, a V4L2 device, an RTSP stream, a GStreamer pipeline.

URL forms: ``file:clip.mp4`` (or a bare path ending in a video extension), ``device:0`` or
``/dev/video0``, ``rtsp://...``, ``gst:<pipeline ending in appsink>``, and ``csi:N`` (a Jetson CSI
camera: :func:`csi_pipeline` builds the ``nvarguscamerasrc`` pipeline; ``csi:0?width=1920&height=1080&fps=30&flip=0``).

A video file is read on the clock's schedule: frame ``i`` becomes available at
``t0 + i / fps`` (``t0`` is the clock at the first poll), so a file replays like a camera and, on a
virtual clock, deterministically. Live devices are read by a grab thread. ``stamp`` ``synced`` (the companion's
default) or ``sender`` stamps each frame with its buffer time where OpenCV gives one
(``CAP_PROP_POS_MSEC``: V4L2, GStreamer, RTSP; :class:`~companion.sources.stamps.BufferStamp`),
``arrival`` (and a frame without one) with the clock when it is grabbed; both less the configured
exposure delay (:class:`~companion.sources.stamps.ArrivalStamp`). GStreamer pipelines need an OpenCV built with
GStreamer (JetPack's ``python3-opencv``; the pip wheels have none): said in one line when it is not.
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path
from urllib.parse import parse_qs

from companion.sources.base import FrameSource, RawFrame, SourceError
from companion.sources.stamps import ArrivalStamp, BufferStamp
from pvtpp.clock import Clock

log = logging.getLogger(__name__)

VIDEO_EXTENSIONS = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mts", ".mpg", ".mpeg")


class VideoFileSource(FrameSource):
    live = False

    def __init__(self, path: str | Path, clock: Clock, *, fps: float | None = None, expected_hw=None) -> None:
        super().__init__(expected_hw)
        import cv2

        self.path = Path(path)
        if not self.path.is_file():
            raise SourceError(f"video file {self.path} does not exist")
        self._cap = cv2.VideoCapture(str(self.path))
        if not self._cap.isOpened():
            raise SourceError(f"video file {self.path}: OpenCV cannot open it")
        file_fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = float(fps) if fps else (file_fps if file_fps > 0 else 30.0)
        self.clock = clock
        self._t0: float | None = None
        self._next = 0
        self._done = False

    def _poll_raw(self) -> list[RawFrame]:
        now = self.clock.now_s()
        if self._t0 is None:
            self._t0 = now
        out = []
        while not self._done and self._t0 + self._next / self.fps <= now + 1e-9:
            ok, img = self._cap.read()
            if not ok:
                self._done = True
                break
            out.append(RawFrame(self._next, self._t0 + self._next / self.fps, img))
            self._next += 1
        return out

    def exhausted(self) -> bool:
        return self._done

    def close(self) -> None:
        self._cap.release()


#: what ``csi:N?KEY=VALUE`` may set, and the defaults (a 1080p30 IMX219 / IMX477 mode)
CSI_DEFAULTS = {"width": 1920, "height": 1080, "fps": 30, "flip": 0}


def csi_pipeline(spec: str) -> str:
    """The GStreamer pipeline of a Jetson CSI camera ``spec`` (``N[?width=W&height=H&fps=F&flip=M]``):
    ``nvarguscamerasrc`` into NVMM NV12, ``nvvidconv`` (flip-method) to BGRx, ``videoconvert`` to
    BGR, and an ``appsink`` that keeps only the newest frame."""
    sensor, _, query = spec.partition("?")
    if not sensor.isdigit():
        raise SourceError(f"csi:{spec}: expected csi:SENSOR_ID (a number), e.g. csi:0")
    opts = dict(CSI_DEFAULTS)
    for key, values in parse_qs(query, keep_blank_values=True).items():
        if key not in opts:
            raise SourceError(f"csi:{spec}: unknown option {key!r} (known: {', '.join(CSI_DEFAULTS)})")
        if not values[-1].isdigit():
            raise SourceError(f"csi:{spec}: {key} must be a whole number, got {values[-1]!r}")
        opts[key] = int(values[-1])
    if not (opts["width"] > 0 and opts["height"] > 0 and opts["fps"] > 0 and 0 <= opts["flip"] <= 7):
        raise SourceError(f"csi:{spec}: width, height and fps must be > 0, flip 0..7")
    w, h, fps = opts["width"], opts["height"], opts["fps"]
    return (
        f"nvarguscamerasrc sensor-id={int(sensor)} ! "
        f"video/x-raw(memory:NVMM),width={w},height={h},framerate={fps}/1,format=NV12 ! "
        f"nvvidconv flip-method={opts['flip']} ! video/x-raw,width={w},height={h},format=BGRx ! "
        "videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1 sync=false"
    )


def opencv_has_gstreamer() -> bool:
    """Whether this OpenCV was built with GStreamer (its build information says ``GStreamer: YES``)."""
    import cv2

    for line in cv2.getBuildInformation().splitlines():
        if line.strip().startswith("GStreamer:"):
            return "YES" in line.split(":", 1)[1]
    return False


def check_gstreamer_pipeline(pipeline: str) -> None:
    """A pipeline OpenCV can read: it ends in ``appsink`` and this OpenCV has GStreamer."""
    last = pipeline.rsplit("!", 1)[-1].split()
    if not last or last[0] != "appsink":
        raise SourceError(f"GStreamer pipeline must end in appsink: {pipeline!r}")
    if not opencv_has_gstreamer():
        raise SourceError(
            "this OpenCV has no GStreamer (the pip wheels are built without it): use the system "
            "OpenCV (JetPack's python3-opencv) for gst: and csi: cameras"
        )


class LiveCaptureSource(FrameSource):
    """A device, RTSP stream or GStreamer pipeline read by a background grab thread.

    A failed read ends the grab thread and sets :attr:`failure`; the owner reopens the source
    (:meth:`reopen`) on its back-off schedule. A live source is never :meth:`exhausted`.
    """

    reopenable = True

    def __init__(
        self,
        target: str | int,
        clock: Clock,
        *,
        gstreamer: bool = False,
        expected_hw=None,
        exposure: ArrivalStamp | None = None,
        stamp: str = "arrival",
    ) -> None:
        super().__init__(expected_hw)
        if stamp not in ("arrival", "synced", "sender"):
            raise SourceError(f"camera stamp must be arrival, synced or sender, got {stamp!r}")
        if gstreamer:
            check_gstreamer_pipeline(str(target))
        self.target = target
        self.gstreamer = gstreamer
        self.clock = clock
        self.exposure = exposure or ArrivalStamp()
        #: buffer-time stamps (None: ``stamp: arrival``)
        self.buffer_stamp = None if stamp == "arrival" else BufferStamp(self.exposure, stamp)
        self._jitter_logged = False
        self._lock = threading.Lock()
        self._pending: list[RawFrame] = []
        self._stop = threading.Event()
        self._index = 0  # frame indices go on across reopenings (a frame index is never reused)
        self._failed: str | None = None
        self._cap = self._open()
        self._thread = self._start_grab()
        described = self.exposure if self.buffer_stamp is None else self.buffer_stamp
        log.info("camera %r: %s", target, described.describe())

    @property
    def arrival_stamp(self) -> ArrivalStamp:
        return self.exposure

    def _open(self):
        import cv2

        t = self.target
        cap = cv2.VideoCapture(t, cv2.CAP_GSTREAMER) if self.gstreamer else cv2.VideoCapture(t)
        if not cap.isOpened():
            raise SourceError(f"camera {t!r}: OpenCV cannot open it")
        return cap

    def _start_grab(self) -> threading.Thread:
        th = threading.Thread(target=self._grab_loop, name="capture-grab", daemon=True)
        th.start()
        return th

    @property
    def failure(self) -> str | None:
        return self._failed

    def reopen(self) -> None:
        """Release the failed capture and open the target again (the grab thread restarts)."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._cap.release()
        self._cap = self._open()  # SourceError when the device is not back yet
        self._stop = threading.Event()
        self._failed = None
        if self.buffer_stamp is not None:
            self.buffer_stamp.reset()
        self._thread = self._start_grab()
        log.info("camera %r reopened", self.target)

    def _grab_loop(self) -> None:
        while not self._stop.is_set():
            ok, img = self._cap.read()
            t_arrival = self.clock.now_s()
            if not ok:
                log.warning("camera %r: read failed; stopping the grab thread", self.target)
                self._failed = "read failed"
                return
            t = self._stamp(t_arrival)
            with self._lock:
                self._pending.append(RawFrame(self._index, t, img))
                if len(self._pending) > 64:  # the pipeline only wants the newest anyway
                    self._pending.pop(0)
                    self.stats.skip("queue_overflow")
            self._index += 1

    def _stamp(self, t_arrival_s: float) -> float:
        """The frame just read: its buffer time mapped (:attr:`buffer_stamp`) or its arrival."""
        b = self.buffer_stamp
        if b is None:
            return self.exposure.stamp(t_arrival_s)
        import cv2

        t = b.stamp(t_arrival_s, float(self._cap.get(cv2.CAP_PROP_POS_MSEC)) / 1000.0)
        if not self._jitter_logged and b.n_buffer >= 30:
            self._jitter_logged = True
            log.info(
                "camera %r: %d frames on buffer times, %d at arrival; arrival jitter %.1f ms kept out of the stamps",
                self.target,
                b.n_buffer,
                b.n_arrival,
                (b.arrival_jitter_s() or 0.0) * 1e3,
            )
        return t

    @property
    def stamp_kind(self) -> str:
        b = self.buffer_stamp
        return "arrival" if b is None or b.n_buffer == 0 else f"buffer-{b.mode}"

    def _poll_raw(self) -> list[RawFrame]:
        with self._lock:
            out, self._pending = self._pending, []
        return out

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._cap.release()
