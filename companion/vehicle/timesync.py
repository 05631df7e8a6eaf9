"""The autopilot's clock on the companion's, from MAVLink TIMESYNC (the pymavlink link's).

The MAVLink time-synchronisation exchange: the companion sends ``TIMESYNC`` with ``tc1 = 0`` and
``ts1`` its own time (ns); the autopilot answers with ``tc1`` its time (ns since boot on PX4 and
ArduPilot, the clock of its ``time_boot_ms``) and ``ts1`` mirrored. A reply received at ``t_recv``
gives the round trip ``rtt = t_recv - ts1`` and, taking the two legs as equal, the offset
``tc1 - (ts1 + t_recv) / 2`` (autopilot minus companion) with at most ``rtt / 2`` error.
:class:`Timesync` keeps the replies of the last ``window`` requests and uses the one of the
shortest round trip (the least queueing on the way); a reply whose ``ts1`` is none of our pending
requests (a GCS's exchange on the same link) or whose round trip is over ``max_rtt_s`` is dropped.
The autopilot's own requests (``tc1 = 0``: PX4 and ArduPilot sync an onboard computer's clock
the same way) are answered as they answer ours: ``tc1`` our time, ``ts1`` mirrored.

This removes what the smallest arrival - sent offset of :class:`~companion.sources.stamps.
CaptureSync` leaves in the stamps: the link's minimum one-way delay (about 1 ms of a MAVLink
message at 921600 baud, more on a radio).
"""

from __future__ import annotations

import collections
import logging
import math
from dataclasses import dataclass

from pvtpp.fieldchecks import require_positive

__all__ = ["NS_PER_S", "Timesync", "TimesyncSample"]

log = logging.getLogger(__name__)

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class TimesyncSample:
    """One answered request."""

    t_sent_s: float  #: our clock when the request left
    t_received_s: float  #: our clock when the reply arrived
    t_remote_s: float  #: the autopilot's clock when it answered (``tc1``)

    @property
    def rtt_s(self) -> float:
        return self.t_received_s - self.t_sent_s

    @property
    def offset_s(self) -> float:
        """The autopilot's clock minus ours."""
        return self.t_remote_s - (self.t_sent_s + self.t_received_s) / 2.0


class Timesync:
    """The TIMESYNC exchange's state (see the module docstring); times in seconds of our clock:
    a request every ``interval_s``, the offset the best of the last ``window`` replies, a round
    trip over ``max_rtt_s`` dropped."""

    def __init__(self, interval_s: float = 1.0, window: int = 10, max_rtt_s: float = 0.5) -> None:
        self.interval_s = interval_s
        self.window = window
        self.max_rtt_s = max_rtt_s
        require_positive(self, "interval_s", "window", "max_rtt_s", where="timesync")
        self._pending: collections.OrderedDict[int, float] = collections.OrderedDict()
        self._samples: collections.deque[TimesyncSample] = collections.deque(maxlen=int(self.window))
        self._t_next_s = -math.inf
        self.n_requests = 0
        self.n_replies = 0
        self.n_dropped = 0  #: replies not to a pending request, or too slow
        self.n_requests_seen = 0  #: the autopilot's own requests (each answered)
        self._last_remote_ns = -1

    def due(self, now_s: float) -> bool:
        return now_s >= self._t_next_s

    def request(self, now_s: float) -> tuple[int, int]:
        """``(tc1, ts1)`` of a request sent now."""
        ts1 = round(now_s * NS_PER_S)
        self._pending[ts1] = now_s
        while len(self._pending) > self.window:
            self._pending.popitem(last=False)
        self._t_next_s = now_s + self.interval_s
        self.n_requests += 1
        return 0, ts1

    def on_message(self, tc1: int, ts1: int, now_s: float) -> tuple[int, int] | None:
        """Take one TIMESYNC received now: a reply to a pending request is kept; a request
        (``tc1 = 0``: the autopilot syncing its clock on ours) gets the ``(tc1, ts1)`` of our
        answer (our time now, its ``ts1``); anything else is counted and dropped."""
        if tc1 == 0:
            self.n_requests_seen += 1
            return round(now_s * NS_PER_S), int(ts1)
        t_sent = self._pending.pop(int(ts1), None)
        if t_sent is None or not 0.0 <= now_s - t_sent <= self.max_rtt_s:
            self.n_dropped += 1
            return None
        if tc1 < self._last_remote_ns:  # the autopilot's clock went back: it rebooted
            log.info("timesync: the autopilot's clock restarted; offsets from before are dropped")
            self._samples.clear()
        self._last_remote_ns = tc1
        sample = TimesyncSample(t_sent, now_s, tc1 / NS_PER_S)
        if not self._samples:
            log.info(
                "timesync: the autopilot's clock is ours %+.6f s (within %.3f ms: round trip %.3f ms)",
                sample.offset_s,
                sample.rtt_s * 500.0,
                sample.rtt_s * 1e3,
            )
        self._samples.append(sample)
        self.n_replies += 1
        return None

    def reset(self) -> None:
        """Forget the replies (the autopilot rebooted: its clock starts again)."""
        self._samples.clear()
        self._pending.clear()
        self._t_next_s = -math.inf

    def best(self) -> TimesyncSample | None:
        """The reply of the shortest round trip among the last :attr:`window` (None before one)."""
        return min(self._samples, key=lambda s: s.rtt_s) if self._samples else None

    @property
    def offset_s(self) -> float | None:
        """The autopilot's clock minus ours (None before the first reply)."""
        b = self.best()
        return None if b is None else b.offset_s

    @property
    def uncertainty_s(self) -> float | None:
        """How far :attr:`offset_s` may be off: half its round trip (None before the first reply)."""
        b = self.best()
        return None if b is None else b.rtt_s / 2.0

    def to_local(self, t_remote_s: float) -> float | None:
        """A time of the autopilot's clock on ours (None before the first reply)."""
        off = self.offset_s
        return None if off is None else t_remote_s - off
