"""Frame sources, chosen by URL (see :func:`open_source`)."""

from __future__ import annotations

from typing import Any

from companion.sources.base import Frame, FrameSource, RawFrame, SourceError, SourceStats, check_image
from pvtpp.clock import Clock

__all__ = ["Frame", "FrameSource", "RawFrame", "SourceError", "SourceStats", "check_image", "open_source"]


def open_source(url: str, clock: Clock, **kwargs: Any) -> FrameSource:
    """Open a camera by URL.

    ``zenoh:`` / ``zenoh://HOST:PORT[/key]`` (frames in companion.wire format),
    ``file:PATH`` or a path with a video extension, ``device:N`` or ``/dev/videoN`` (V4L2),
    ``rtsp://...``, ``http://`` / ``https://`` / ``mjpeg://`` (MJPEG over HTTP),
    ``gst:PIPELINE`` (GStreamer, ending in appsink), ``csi:N[?width=&height=&fps=&flip=]`` (a
    Jetson CSI camera through nvarguscamerasrc), ``replay:FLIGHT.jsonl?video=FILE`` (a recorded flight).
    Keyword arguments go to the backend (``expected_hw``; ``stamp``, ``session`` and ``namespace``
    for zenoh, ``stamp`` also for OpenCV live captures (their buffer times); ``fps`` for files;
    ``exposure``, an :class:`~companion.sources.stamps.ArrivalStamp`, for live cameras) and are dropped where they do not apply.
    """
    from companion.sources.capture import VIDEO_EXTENSIONS

    zenoh_only = ("session", "namespace")
    if url.startswith("zenoh:"):
        from companion.sources.zenoh_stream import ZenohFrameSource

        kwargs.pop("exposure", None)
        return ZenohFrameSource(url, clock, **kwargs)
    for key in zenoh_only:
        kwargs.pop(key, None)
    if url.startswith("replay:"):
        from companion.sources.replay import ReplaySource

        kwargs.pop("exposure", None)
        kwargs.pop("stamp", None)
        return ReplaySource(url, clock, **kwargs)
    if url.startswith("file:") or url.lower().endswith(VIDEO_EXTENSIONS):
        from companion.sources.capture import VideoFileSource

        kwargs.pop("exposure", None)
        kwargs.pop("stamp", None)
        path = url[len("file:") :] if url.startswith("file:") else url
        return VideoFileSource(path, clock, **kwargs)
    kwargs.pop("fps", None)
    from companion.sources.mjpeg import MJPEG_SCHEMES

    if url.startswith(MJPEG_SCHEMES):
        from companion.sources.mjpeg import MjpegSource

        kwargs.pop("stamp", None)  # an MJPEG part carries no time: stamped at arrival
        return MjpegSource(url, clock, **kwargs)
    from companion.sources.capture import LiveCaptureSource, csi_pipeline

    if url.startswith("device:"):
        dev = url[len("device:") :]
        return LiveCaptureSource(int(dev) if dev.isdigit() else dev, clock, **kwargs)
    if url.startswith("/dev/video"):
        return LiveCaptureSource(url, clock, **kwargs)
    if url.startswith(("rtsp://", "rtsps://")):
        return LiveCaptureSource(url, clock, **kwargs)
    if url.startswith("gst:"):
        return LiveCaptureSource(url[len("gst:") :], clock, gstreamer=True, **kwargs)
    if url.startswith("csi:"):
        return LiveCaptureSource(csi_pipeline(url[len("csi:") :]), clock, gstreamer=True, **kwargs)
    raise SourceError(
        f"camera URL {url!r} is not understood (use zenoh:, file:, device:N, /dev/videoN, rtsp://, "
        "http:// or mjpeg://, gst:, csi:N, replay:)"
    )
