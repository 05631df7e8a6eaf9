"""MJPEG over HTTP (``multipart/x-mixed-replace``): IP cameras, ``mjpg-streamer``, ``ustreamer``.

URL forms: ``http://HOST[:PORT]/PATH``, ``https://...`` and ``mjpeg://HOST[:PORT]/PATH`` (the same
stream over plain HTTP). The standard library's :mod:`http.client` reads the stream in a
background thread; each part's JPEG is queued with its arrival time and decoded
(``cv2.imdecode``) in :meth:`MjpegSource.poll`, so a part that does not decode is counted
(``undecodable``) and skipped, as any bad frame. A part is read by its ``Content-Length`` when the
server sends one, else up to the next boundary.

Stamps: a stream says nothing about exposure, so a frame is stamped at its arrival minus the
configured exposure-to-arrival delay (:class:`~companion.sources.stamps.ArrivalStamp`,
``camera.exposure_delay_ms``), with the stamp's uncertainty logged when the camera opens.

When the stream ends or a read fails (the server went away, a socket timeout), :attr:`failure`
says why and the owner reopens the source on its back-off schedule
(:class:`~companion.sources.recovery.SourceRecovery`); :meth:`reopen` connects once and raises
:class:`SourceError` while the server is not back. Frame indices go on across reconnections.
"""

from __future__ import annotations

import contextlib
import http.client
import logging
import socket
import threading
from dataclasses import dataclass
from urllib.parse import urlsplit

from companion.sources.arrivals import ArrivalCounter
from companion.sources.base import FrameSource, RawFrame, SourceError
from companion.sources.stamps import ArrivalStamp
from pvtpp.clock import Clock

log = logging.getLogger(__name__)

__all__ = ["MJPEG_SCHEMES", "MjpegSource", "MjpegUrl", "parse_mjpeg_url"]

MJPEG_SCHEMES = ("http://", "https://", "mjpeg://")
#: the longest part (JPEG bytes) accepted; a longer one is a broken stream
MAX_PART_BYTES = 32 * 1024 * 1024
_MAX_LINE = 4096
_BODY_CHUNK = 1 << 20


@dataclass(frozen=True)
class MjpegUrl:
    host: str
    port: int
    path: str
    tls: bool


def parse_mjpeg_url(url: str) -> MjpegUrl:
    """Host, port, path (with its query) and TLS of an MJPEG camera URL."""
    if not url.startswith(MJPEG_SCHEMES):
        raise SourceError(f"not an MJPEG URL: {url!r} (use http://, https:// or mjpeg://)")
    parts = urlsplit(url)
    tls = parts.scheme == "https"
    if not parts.hostname:
        raise SourceError(f"MJPEG URL {url!r}: no host")
    try:
        port = parts.port or (443 if tls else 80)
    except ValueError:
        raise SourceError(f"MJPEG URL {url!r}: the port is not a number in 1..65535") from None
    path = (parts.path or "/") + (f"?{parts.query}" if parts.query else "")
    return MjpegUrl(parts.hostname, port, path, tls)


class _StreamEnded(Exception):
    pass


class MjpegSource(FrameSource):
    """A live MJPEG stream; see the module docstring."""

    reopenable = True

    def __init__(
        self,
        url: str,
        clock: Clock,
        *,
        exposure: ArrivalStamp | None = None,
        expected_hw: tuple[int, int] | None = None,
        timeout_s: float = 2.0,
        max_queue: int = 64,
    ) -> None:
        super().__init__(expected_hw)
        if not timeout_s > 0:
            raise SourceError(f"MJPEG source: timeout_s must be > 0, got {timeout_s}")
        self.url = url
        self.where = parse_mjpeg_url(url)
        self.clock = clock
        self.exposure = exposure or ArrivalStamp()
        self.timeout_s = float(timeout_s)
        self._max_queue = int(max_queue)
        self._arrivals = ArrivalCounter()  # its lock also guards the queue and the index
        self._queue: list[tuple[int, float, bytes]] = []
        self._index = 0  # frame indices go on across reconnections
        self._failed: str | None = None
        self._stop = threading.Event()
        self._sock: socket.socket | None = None
        self._conn, self._resp, self._boundary = self._connect()
        self._thread = self._start()
        log.info("MJPEG camera %s: %s", url, self.exposure.describe())

    # ----- connection --------------------------------------------------------------------------
    def _connect(self):
        w = self.where
        cls = http.client.HTTPSConnection if w.tls else http.client.HTTPConnection
        conn = cls(w.host, w.port, timeout=self.timeout_s)
        try:
            conn.connect()
            self._sock = conn.sock  # kept: the response owns it once the request is answered
            conn.request("GET", w.path, headers={"Accept": "multipart/x-mixed-replace, image/jpeg"})
            resp = conn.getresponse()
        except (OSError, http.client.HTTPException) as exc:
            conn.close()
            raise SourceError(f"MJPEG camera {self.url}: cannot connect: {exc}") from exc
        ctype = resp.getheader("Content-Type", "")
        if resp.status != 200 or not ctype.lower().startswith("multipart/"):
            conn.close()
            raise SourceError(
                f"MJPEG camera {self.url}: HTTP {resp.status}, content type {ctype!r} "
                "(expected 200 and multipart/x-mixed-replace)"
            )
        boundary = _boundary_of(ctype)
        if boundary is None:
            conn.close()
            raise SourceError(f"MJPEG camera {self.url}: content type {ctype!r} names no boundary")
        return conn, resp, boundary

    def _start(self) -> threading.Thread:
        th = threading.Thread(target=self._read_loop, name="mjpeg-read", daemon=True)
        th.start()
        return th

    @property
    def arrival_stamp(self) -> ArrivalStamp:
        return self.exposure

    @property
    def failure(self) -> str | None:
        return self._failed

    def reopen(self) -> None:
        """Connect again after a :attr:`failure` (:class:`SourceError` while the server is not back)."""
        self._shutdown()
        self._conn, self._resp, self._boundary = self._connect()
        self._stop = threading.Event()
        self._failed = None
        self._thread = self._start()
        log.info("MJPEG camera %s reconnected", self.url)

    def _shutdown(self) -> None:
        """Stop the read thread: the socket is shut down so that a blocked read returns now."""
        self._stop.set()
        with contextlib.suppress(OSError):  # already closed by the peer
            self._sock.shutdown(socket.SHUT_RDWR)
        self._thread.join(timeout=self.timeout_s + 1.0)
        self._resp.close()  # after the thread: closing under a blocked read races with it
        self._conn.close()

    # ----- the read thread ---------------------------------------------------------------------
    def _read_loop(self) -> None:
        reader = _PartReader(self._resp, self._boundary)
        try:
            while not self._stop.is_set():
                data = reader.next_part()
                t = self.exposure.stamp(self.clock.now_s())
                with self._arrivals.cond:
                    self._queue.append((self._index, t, data))
                    if len(self._queue) > self._max_queue:  # the pipeline only wants the newest
                        self._queue.pop(0)
                        self.stats.skip("queue_overflow")
                    self._index += 1
                    self._arrivals.arrived()
        except (OSError, ValueError, http.client.HTTPException, _StreamEnded) as exc:
            if not self._stop.is_set():
                why = str(exc) or type(exc).__name__
                log.warning("MJPEG camera %s: %s; stopping the read thread", self.url, why)
                self._failed = f"stream ended: {why}"
                self._arrivals.wake()

    # ----- frames ------------------------------------------------------------------------------
    @property
    def n_arrived(self) -> int:
        return self._arrivals.n

    def wait_arrived(self, n: int, timeout_s: float) -> bool:
        """Block (wall time) until ``n`` parts have arrived in all, or the stream failed."""
        return self._arrivals.wait(n, timeout_s, ended=lambda: self._failed is not None)

    def _poll_raw(self) -> list[RawFrame]:
        import cv2
        import numpy as np

        with self._arrivals.cond:
            items, self._queue = self._queue, []
        out = []
        for index, t, data in items:
            img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
            if img is None:
                self.count_undecodable(str(index), ValueError(f"{len(data)} bytes are not a JPEG"))
                continue
            out.append(RawFrame(index, t, img))
        return out

    def close(self) -> None:
        self._shutdown()


def _boundary_of(content_type: str) -> bytes | None:
    for param in content_type.split(";")[1:]:
        key, _, value = param.strip().partition("=")
        if key.strip().lower() == "boundary" and value.strip():
            b = value.strip().strip('"')
            return (b if b.startswith("--") else "--" + b).encode("latin-1")
    return None


class _PartReader:
    """Reads the parts of one multipart response (a line can be put back for the next part)."""

    def __init__(self, resp, boundary: bytes) -> None:
        self.resp = resp
        self.boundary = boundary
        self._pending: bytes | None = None

    def _readline(self, limit: int = _MAX_LINE) -> bytes:
        """One line (a header line: at most ``limit`` bytes; a body chunk may stop short of its end)."""
        if self._pending is not None:
            line, self._pending = self._pending, None
            return line
        line = self.resp.readline(limit + 1)
        if not line:
            raise _StreamEnded("the server closed the stream")
        if limit == _MAX_LINE and len(line) > limit:
            raise ValueError("a header line of the stream is too long")
        return line

    def next_part(self) -> bytes:
        """The next part's body: skip to the boundary line, read the part's headers, then its
        ``Content-Length`` bytes (or up to the next boundary when it has none)."""
        b = self.boundary
        while True:
            line = self._readline().strip()
            if line == b:
                break
            if line == b + b"--":
                raise _StreamEnded("the server ended the multipart stream")
        length: int | None = None
        while True:
            line = self._readline().strip()
            if not line:
                break
            key, _, value = line.partition(b":")
            if key.strip().lower() == b"content-length":
                try:
                    length = int(value.strip())
                except ValueError:
                    raise ValueError(f"bad Content-Length {value.strip()!r}") from None
                if not 0 < length <= MAX_PART_BYTES:
                    raise ValueError(f"Content-Length {length} out of range")
        if length is not None:
            data = self.resp.read(length)
            if len(data) < length:
                raise _StreamEnded(f"the stream ended inside a part ({len(data)} of {length} bytes)")
            return data
        # no length: the body runs up to the next boundary line, put back for the next part
        chunks: list[bytes] = []
        size = 0
        at_line_start = True
        while True:
            chunk = self._readline(_BODY_CHUNK)
            if at_line_start and chunk.strip() in (b, b + b"--"):
                self._pending = chunk
                break
            at_line_start = chunk.endswith(b"\n")
            chunks.append(chunk)
            size += len(chunk)
            if size > MAX_PART_BYTES:
                raise ValueError("a part without Content-Length is too long")
        body = b"".join(chunks)
        return body[:-2] if body.endswith(b"\r\n") else body
