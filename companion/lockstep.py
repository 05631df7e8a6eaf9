"""Lockstep with ``flight_sim``: the simulator's ticks drive the companion's virtual clock.

Protocol (per tick): the sim publishes the camera frames (and ground truth) with exposure in
``(t_prev, t]``, then ``LockstepTick(tick_index, t_ns, frames_in_tick, n_mavlink)``. The companion
waits until it holds those frames (and their ground truth, one message per frame, when the
flight log records it) and the ``n_mavlink`` MAVLink messages the sim sent on its link
since the previous tick, sets its :class:`~pvtpp.clock.VirtualClock` to ``t``, runs one
:meth:`Companion.step` (tracker results become available according to the emulated latency),
sends the MAVLink messages it issues at ``t`` and publishes ``LockstepDone(tick_index,
n_mavlink_sent, participant_id)`` on ``keys().done(participant)``.

Nothing here depends on wall time except the stall guard (``timeout_s``): a run with the same
scenario, seed and latency profile gives the same flight log, bit for bit.
"""

from __future__ import annotations

import logging
import queue
import threading
from dataclasses import dataclass
from typing import Any

from companion.app import Companion
from companion.wire import LockstepDone, LockstepTick, WireError, keys
from pvtpp.clock import VirtualClock

log = logging.getLogger(__name__)


class LockstepError(RuntimeError):
    """The sim and the companion disagree (missing frames or messages, a tick out of order)."""


@dataclass
class LockstepStats:
    ticks: int = 0
    frames_expected: int = 0
    mavlink_expected: int = 0
    mavlink_sent: int = 0


class LockstepDriver:
    def __init__(
        self,
        companion: Companion,
        session: Any,
        clock: VirtualClock,
        *,
        namespace: str = "pvtpp",
        participant: str = "companion",
        participant_id: int = 1,
        timeout_s: float = 30.0,
        wait_ground_truth: bool = True,
    ) -> None:
        if not isinstance(clock, VirtualClock):
            raise TypeError("lockstep needs a VirtualClock")
        if not callable(getattr(companion.vehicle, "wait_received", None)):
            # fail before the first tick, not at the first tick that carries MAVLink
            raise LockstepError(
                f"{type(companion.vehicle).__name__} cannot be a lockstep participant: it does not "
                "count the MAVLink messages it receives (wait_received); use the pymavlink link"
            )
        self.companion = companion
        self.clock = clock
        self.timeout_s = timeout_s
        self.participant_id = participant_id
        self.stats = LockstepStats()
        self.wait_ground_truth = wait_ground_truth and companion.ground_truth is not None
        self._gt_base = companion.ground_truth.n_received if self.wait_ground_truth else 0
        self._ticks: queue.Queue[bytes] = queue.Queue()
        k = keys(namespace)
        self._sub = session.declare_subscriber(k.tick, lambda s: self._ticks.put(s.payload.to_bytes()))
        self._pub = session.declare_publisher(k.done(participant))
        self._last_tick: int | None = None
        self._mav_base = companion.vehicle.n_received
        self._frames_base = getattr(companion.source, "n_arrived", 0)

    def handle(self, tick: LockstepTick) -> LockstepDone:
        comp = self.companion
        if self._last_tick is not None and tick.tick_index != self._last_tick + 1:
            raise LockstepError(f"tick {tick.tick_index} after tick {self._last_tick}: a tick was lost")
        self._last_tick = tick.tick_index
        self.stats.frames_expected += tick.frames_in_tick
        self.stats.mavlink_expected += tick.n_mavlink
        n0 = comp.vehicle.n_sent  # replies sent while reading the tick's messages count too
        src = comp.source
        if hasattr(src, "wait_arrived"):
            want = self._frames_base + self.stats.frames_expected
            if not src.wait_arrived(want, self.timeout_s):
                raise LockstepError(
                    f"tick {tick.tick_index}: {src.n_arrived} frames arrived, expected {want}"
                )
        if self.wait_ground_truth:
            want = self._gt_base + self.stats.frames_expected  # one GroundTruth per frame
            if not comp.ground_truth.wait_received(want, self.timeout_s):
                raise LockstepError(
                    f"tick {tick.tick_index}: {comp.ground_truth.n_received} ground-truth messages, expected {want} "
                    "(set lockstep.wait_ground_truth=false for a sim without ground truth)"
                )
        if tick.n_mavlink:
            wait = getattr(comp.vehicle, "wait_received", None)
            if wait is None:
                raise LockstepError(f"{type(comp.vehicle).__name__} cannot count messages for lockstep")
            want = self._mav_base + self.stats.mavlink_expected
            if not wait(want, self.clock.now_s(), self.timeout_s):
                raise LockstepError(
                    f"tick {tick.tick_index}: {comp.vehicle.n_received - self._mav_base} MAVLink messages "
                    f"received, expected {self.stats.mavlink_expected}"
                )
        self.clock.set_ns(tick.t_ns)
        comp.step()
        n = comp.vehicle.n_sent - n0
        self.stats.ticks += 1
        self.stats.mavlink_sent += n
        done = LockstepDone(tick.tick_index, n, self.participant_id)
        self._pub.put(done.pack())
        return done

    def run(self, stop: threading.Event | None = None, max_ticks: int | None = None) -> LockstepStats:
        """Handle ticks until ``stop`` is set, ``max_ticks`` were handled, or the sim goes quiet."""
        stop = stop or threading.Event()
        while not stop.is_set() and (max_ticks is None or self.stats.ticks < max_ticks):
            try:
                payload = self._ticks.get(timeout=self.timeout_s)
            except queue.Empty:
                log.info("no lockstep tick for %.0f s: the sim stopped", self.timeout_s)
                break
            try:
                tick = LockstepTick.unpack(payload)
            except WireError as exc:
                raise LockstepError(f"bad tick payload: {exc}") from exc
            self.handle(tick)
        return self.stats

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()
