"""Frames from a zenoh key (``flight-sim serve`` or a camera process), in companion.wire format.

URL forms: ``zenoh:`` (defaults: connect ``tcp/127.0.0.1:7447``, key ``pvtpp/camera/frame``),
``zenoh://HOST:PORT`` and ``zenoh://HOST:PORT/some/key``. Add ``?listen=1`` to listen on the
endpoint instead of connecting to it.
"""

from __future__ import annotations

import collections
import logging
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs, urlsplit

from companion.sources.arrivals import ArrivalCounter
from companion.sources.base import FrameSource, RawFrame, SourceError
from companion.sources.stamps import CaptureSync
from companion.wire import DEFAULT_ZENOH_ENDPOINT, WireError, decode_frame, keys, zenoh_config
from pvtpp.clock import Clock

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ZenohUrl:
    endpoint: str
    key: str
    listen: bool


def parse_zenoh_url(url: str, namespace: str = "pvtpp") -> ZenohUrl:
    """The endpoint, key and mode of a zenoh camera URL; no key means ``keys(namespace).frames``."""
    if not url.startswith("zenoh:"):
        raise SourceError(f"not a zenoh URL: {url!r}")
    rest = url[len("zenoh:") :]
    if rest in ("", "//"):
        return ZenohUrl(DEFAULT_ZENOH_ENDPOINT, keys(namespace).frames, False)
    parts = urlsplit(url)
    if not parts.netloc:
        raise SourceError(f"zenoh URL {url!r}: expected zenoh://HOST:PORT[/key]")
    host, _, port = parts.netloc.rpartition(":")
    if not host or not port.isdigit():
        raise SourceError(f"zenoh URL {url!r}: '{parts.netloc}' is not HOST:PORT")
    key = parts.path.strip("/") or keys(namespace).frames
    q = parse_qs(parts.query)
    listen = q.get("listen", ["0"])[0] in ("1", "true", "yes")
    return ZenohUrl(f"tcp/{host}:{port}", key, listen)


class ZenohFrameSource(FrameSource):
    """Subscribes to the frame key; frames are decoded in :meth:`poll` (bad payloads are counted).

    Capture stamps on the companion's clock:

    * ``stamp="sender"``: the capture time in the frame header as it is (lockstep, where the sim's
      virtual clock is the companion's clock too);
    * ``stamp="synced"`` (real time): the sender's capture time shifted onto our clock by the
      smallest ``arrival - capture`` of the last ``sync_window`` frames, so delivery jitter does
      not reach the stamps, a stamp is never later than its frame's arrival, and a sender clock
      that drifts (a simulator running slower than real time) is followed within the window;
    * ``stamp="arrival"``: our clock when the payload arrived (senders without capture times).
    """

    def __init__(
        self,
        url: str,
        clock: Clock,
        *,
        stamp: str = "synced",
        expected_hw: tuple[int, int] | None = None,
        max_queue: int = 256,
        session: Any = None,
        namespace: str = "pvtpp",
        sync_window: int = 30,
    ) -> None:
        super().__init__(expected_hw)
        if stamp not in ("sender", "synced", "arrival"):
            raise SourceError(f"zenoh source: stamp must be 'sender', 'synced' or 'arrival', got {stamp!r}")
        self._sync = CaptureSync(sync_window)
        self.url = parse_zenoh_url(url, namespace)
        self.clock = clock
        self.stamp = stamp
        self._queue: collections.deque[tuple[float, bytes]] = collections.deque()
        self._max_queue = max_queue
        self._overflow = 0
        self._arrivals = ArrivalCounter()  # its lock also guards the queue
        import zenoh

        self._own_session = session is None
        if session is None:
            cfg = (
                zenoh_config(listen=[self.url.endpoint])
                if self.url.listen
                else zenoh_config(connect=[self.url.endpoint])
            )
            session = zenoh.open(cfg)
        self.session = session
        self._sub = session.declare_subscriber(self.url.key, self._on_sample)
        log.info("zenoh frame source on %s key %s", self.url.endpoint, self.url.key)

    def _on_sample(self, sample: Any) -> None:
        data = sample.payload.to_bytes()
        t = self.clock.now_s()
        with self._arrivals.cond:
            if len(self._queue) >= self._max_queue:
                self._queue.popleft()
                self._overflow += 1
            self._queue.append((t, data))
            self._arrivals.arrived()

    @property
    def n_arrived(self) -> int:
        """Payloads received so far (including ones that will not decode); used by lockstep."""
        return self._arrivals.n

    def wait_arrived(self, n: int, timeout_s: float) -> bool:
        """Block (wall time) until ``n`` payloads have arrived in total."""
        return self._arrivals.wait(n, timeout_s)

    def _poll_raw(self) -> list[RawFrame]:
        with self._arrivals.cond:
            items = list(self._queue)
            self._queue.clear()
            overflow, self._overflow = self._overflow, 0
        for _ in range(overflow):
            self.stats.received += 1
            self.stats.skip("queue_overflow")
        out = []
        for t_arrival, data in items:
            try:
                header, image = decode_frame(data)
            except WireError as exc:
                self.count_undecodable("?", exc)
                continue
            if self.stamp == "sender":
                t = header.t_capture_s
            elif self.stamp == "arrival":
                t = t_arrival
            else:
                t = self._sync.stamp(t_arrival, header.t_capture_s)
            out.append(RawFrame(header.frame_index, t, image, header))
        return out

    def close(self) -> None:
        try:
            self._sub.undeclare()
        finally:
            if self._own_session:
                self.session.close()
