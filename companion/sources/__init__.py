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
    ``rtsp://...``, ``gst:PIPELINE`` (GStreamer, ending in appsink),
    ``replay:FLIGHT.jsonl?video=FILE`` (a recorded flight).
    Keyword arguments go to the backend (``expected_hw``; ``stamp`` and ``session`` for zenoh;
    ``fps`` for files).
    """
    from companion.sources.capture import VIDEO_EXTENSIONS

    if url.startswith("zenoh:"):
        from companion.sources.zenoh_stream import ZenohFrameSource

        return ZenohFrameSource(url, clock, **kwargs)
    if url.startswith("replay:"):
        from companion.sources.replay import ReplaySource

        return ReplaySource(url, clock, **kwargs)
    if url.startswith("file:") or url.lower().endswith(VIDEO_EXTENSIONS):
        from companion.sources.capture import VideoFileSource

        path = url[len("file:") :] if url.startswith("file:") else url
        return VideoFileSource(path, clock, **kwargs)
    kwargs.pop("stamp", None)
    kwargs.pop("session", None)
    kwargs.pop("fps", None)
    from companion.sources.capture import LiveCaptureSource

    if url.startswith("device:"):
        dev = url[len("device:") :]
        return LiveCaptureSource(int(dev) if dev.isdigit() else dev, clock, **kwargs)
    if url.startswith("/dev/video"):
        return LiveCaptureSource(url, clock, **kwargs)
    if url.startswith(("rtsp://", "rtsps://", "http://", "https://")):
        return LiveCaptureSource(url, clock, **kwargs)
    if url.startswith("gst:"):
        return LiveCaptureSource(url[len("gst:") :], clock, gstreamer=True, **kwargs)
    raise SourceError(
        f"camera URL {url!r} is not understood (use zenoh:, file:, device:N, /dev/videoN, rtsp://, gst:, replay:)"
    )
