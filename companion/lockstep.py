"""Lockstep with ``flight_sim``: the simulator's ticks drive its participants (the companion, the
mission's ground station), one :class:`LockstepParticipant` each.

Protocol (per tick): the sim publishes the camera frames (and ground truth) with exposure in
``(t_prev, t]``, then ``LockstepTick(tick_index, t_ns, frames_in_tick, n_mavlink)``. A participant
receives the ticks in order (a lost tick is an error), does its work for the tick and publishes
``LockstepDone(tick_index, n_mavlink_sent, participant_id)`` on ``keys().done(participant)``; the sim
waits for every participant's done before the next tick. What a participant does per tick is a
:class:`TickHandler`:

* the companion (:class:`LockstepDriver`) waits until it holds the tick's frames (and their ground
  truth, one message per frame, when the flight log records it) and the ``n_mavlink`` MAVLink
  messages the sim sent on its link since the previous tick, sets its
  :class:`~pvtpp.clock.VirtualClock` to ``t``, runs one :meth:`Companion.step` (tracker results
  become available according to the emulated latency) and announces the MAVLink messages it sent;
* the mission's ground station (``missions.drive``) steps its flight state machine.

A participant sees the simulator's lockstep come and go as the matching status of its done
publisher (the simulator subscribes to every done): before the first tick, "not up yet" (no match:
the simulator is still starting, wait up to ``start_timeout_s``) is told apart from "gone" (it
matched, then stopped matching: the simulator closed its lockstep, :meth:`TickHandler.on_sim_gone`
at once, without waiting out ``wait_s``). So a participant may start before the simulator.

Nothing here depends on wall time except the stall guards: a run with the same scenario, seed and
latency profile gives the same flight log, bit for bit.
"""

from __future__ import annotations

import logging
import queue
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from companion.app import Companion
from companion.vehicle.base import LinkError
from companion.wire import (
    LOCKSTEP_ENDS_HERE,
    LOCKSTEP_READY_TICK,
    LockstepDone,
    LockstepTick,
    WireError,
    keys,
)
from pvtpp.clock import Clock, MonotonicClock, VirtualClock

__all__ = [
    "LockstepDriver",
    "LockstepError",
    "LockstepParticipant",
    "LockstepStats",
    "TickHandler",
    "TickReply",
]

log = logging.getLogger(__name__)


#: what :meth:`LockstepParticipant.wake` puts among the ticks
_WAKE = object()


class LockstepError(RuntimeError):
    """The sim and a participant disagree (missing frames or messages, a tick out of order)."""


@dataclass
class LockstepStats:
    """Counts of one participant: ticks answered, frames and MAVLink messages the ticks announced
    (all ticks received, in order), MAVLink messages the participant announced sending."""

    ticks: int = 0
    frames_expected: int = 0
    mavlink_expected: int = 0
    mavlink_sent: int = 0


@dataclass(frozen=True)
class TickReply:
    """A handler's answer to a tick: the MAVLink messages it sent at the tick (announced in the
    done) and whether it has finished (the participant stops after answering).

    ``ends_here``: finished, and this tick is answered "the run ends here"
    (:data:`~companion.wire.LOCKSTEP_ENDS_HERE`), not done: the simulator publishes no later tick
    and, once every other participant answered this one, ends its run and closes its lockstep, so
    the run ends at this tick for every participant, its work for it done, whatever the timing of
    the teardown (a participant that answered its last tick let the simulator publish one more,
    which the others took or not depending on how fast the simulator was stopped; one that left
    it unanswered let the simulator be stopped before the others had taken it)."""

    n_mavlink_sent: int = 0
    finished: bool = False
    ends_here: bool = False

    def __post_init__(self) -> None:
        if self.ends_here and (not self.finished or self.n_mavlink_sent):
            raise ValueError("TickReply(ends_here=True) is a finished reply that sent nothing")


class TickHandler(ABC):
    """What a participant does per tick."""

    @abstractmethod
    def on_tick(self, tick: LockstepTick, stats: LockstepStats) -> TickReply | None:
        """Do the tick's work (``stats`` already counts this tick's frames and messages); None: the
        tick was answered before it arrived (see :meth:`LockstepParticipant.answer`), skip it."""

    def after_answer(self) -> None:  # noqa: B027 (a hook: most handlers have nothing to add)
        """Work that follows the tick's answer (done published), before the next tick is read: what
        is due only at a later tick, done while the simulator steps on (default: nothing)."""

    def on_quiet(self) -> bool:
        """No tick arrived within the participant's wait: True to wait on, False to stop (default:
        the sim stopped). May raise to fail the run."""
        return False

    def on_sim_gone(self) -> bool:
        """The simulator's lockstep, seen before, no longer listens (it closed or its process
        ended): True to wait on, False to stop (default: as :meth:`on_quiet`)."""
        return self.on_quiet()


class LockstepParticipant:
    """One participant of the simulator's lockstep: receives the ticks, checks their order, counts
    what they announce, lets a :class:`TickHandler` do the work and publishes the done.

    ``listen=False`` declares only the done publisher (the sim sees the participant) and leaves
    listening to the ticks to :meth:`listen`, for a participant that must not make the sim start.

    ``start_timeout_s`` (None: no start wait): while the simulator's lockstep has not yet matched
    the done publisher and no tick came, :meth:`run` waits up to this many seconds of ``wall``
    time for it (the simulator's start-up) before the tick wait ``wait_s`` applies.
    ``on_sim(listening)`` is called from zenoh's thread each time the simulator's lockstep comes
    or goes (a doorbell for a waiter, see :meth:`watch_sim`).

    ``ready=True``: :meth:`run` says ready (:meth:`say_ready`) as soon as the simulator's lockstep
    listens, for a participant whose subscriptions are all declared when it runs; the simulator
    starts tick 0 once every participant has said ready.
    """

    def __init__(
        self,
        session: Any,
        *,
        participant: str,
        participant_id: int,
        wait_s: float,
        namespace: str = "pvtpp",
        listen: bool = True,
        start_timeout_s: float | None = None,
        wall: Clock | None = None,
        ready: bool = False,
    ) -> None:
        self.participant_id = participant_id
        self.ready = ready
        self._ready_said = False
        self.wait_s = wait_s
        self.start_timeout_s = start_timeout_s
        self._wall = wall or MonotonicClock()
        self.stats = LockstepStats()
        self._session = session
        self._keys = keys(namespace)
        # a SimpleQueue: wake() may put into it from a signal handler (it is reentrant)
        self._ticks: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._sub: Any = None
        self._last_tick: int | None = None
        if listen:
            self.listen()
        # the simulator waits for every done: a full queue must block the put, never drop it
        # (zenoh drops a put under congestion by default)
        import zenoh

        self._pub = session.declare_publisher(
            self._keys.done(participant), congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._watchers: list[Callable[[bool], None]] = []
        self._sim_up = threading.Event()  # the simulator's lockstep matches our done publisher
        self._sim_seen = False  # ... it did at some time (so a lost match means: it is gone)
        self._matching = self._pub.declare_matching_listener(self._on_matching)
        if self.sim_listening:  # matched before the listener was there: it reports changes only
            self._sim_up.set()
            self._sim_seen = True

    @property
    def sim_listening(self) -> bool:
        """The simulator's lockstep subscribes to this participant's done (it waits for it)."""
        return bool(self._pub.matching_status.matching)

    def watch_sim(self, on_sim: Callable[[bool], None]) -> None:
        """Call ``on_sim(listening)`` (from zenoh's thread) whenever the simulator's lockstep comes
        or goes; a waiter rings its doorbell there and reads :attr:`sim_listening` again."""
        self._watchers.append(on_sim)

    # zenoh callback thread
    def _on_matching(self, status: Any) -> None:
        up = bool(status.matching)
        if up:
            self._sim_seen = True
            self._sim_up.set()
        else:
            self._sim_up.clear()
        for fn in self._watchers:
            fn(up)
        self._ticks.put(_WAKE)  # a waiting run() looks again (start wait over, or the sim gone)

    def listen(self) -> None:
        """Start receiving ticks (the simulator starts ticking once someone listens)."""
        if self._sub is None:
            self._sub = self._session.declare_subscriber(
                self._keys.tick, lambda s: self._ticks.put(s.payload.to_bytes())
            )

    def wake(self) -> None:
        """Make a waiting :meth:`run` look at its ``stop`` event now, not when the tick wait runs
        out (a SIGINT while the simulator is gone would otherwise wait ``wait_s``). Safe to call
        from a signal handler."""
        self._ticks.put(_WAKE)

    def say_ready(self) -> bool:
        """Tell the simulator's lockstep, once, that every subscription this participant needs from
        tick 0 on is declared (call it after declaring them, on the same session: zenoh delivers
        them to the simulator before the ready). Only once the simulator listens to our done (a put
        before that reaches nobody); True once said."""
        if not self._ready_said and self.sim_listening:
            self._pub.put(LockstepDone(LOCKSTEP_READY_TICK, 0, self.participant_id).pack())
            self._ready_said = True
        return self._ready_said

    def answer(self, tick_index: int, n_mavlink_sent: int = 0) -> LockstepDone:
        done = LockstepDone(tick_index, n_mavlink_sent, self.participant_id)
        self._pub.put(done.pack())
        return done

    def _receive(self, payload: bytes) -> LockstepTick:
        try:
            tick = LockstepTick.unpack(payload)
        except WireError as exc:
            raise LockstepError(f"bad tick payload: {exc}") from exc
        if self._last_tick is not None and tick.tick_index != self._last_tick + 1:
            raise LockstepError(f"tick {tick.tick_index} after tick {self._last_tick}: a tick was lost")
        self._last_tick = tick.tick_index
        self.stats.frames_expected += tick.frames_in_tick
        self.stats.mavlink_expected += tick.n_mavlink
        return tick

    def run(
        self, handler: TickHandler, stop: threading.Event | None = None, max_ticks: int | None = None
    ) -> LockstepStats:
        """Answer ticks until ``stop`` is set, ``max_ticks`` were answered, the handler finished, or
        no tick came within ``wait_s`` and the handler's :meth:`~TickHandler.on_quiet` says stop."""
        self.listen()
        stop = stop or threading.Event()
        start_end: float | None = None  # wall: the end of the wait for the simulator to come up
        while not stop.is_set() and (max_ticks is None or self.stats.ticks < max_ticks):
            if self.ready:  # the simulator coming up wakes this loop (its matching listener)
                self.say_ready()
            timeout = self.wait_s
            starting = (
                self.start_timeout_s is not None and self._last_tick is None and not self._sim_up.is_set()
            )
            if starting:  # the simulator is not up yet: its start-up, not a stall
                now = self._wall.now_s()
                if start_end is None:
                    start_end = now + self.start_timeout_s
                timeout = start_end - now
                if timeout <= 0:
                    raise LockstepError(
                        f"the simulator's lockstep did not come up within {self.start_timeout_s:g} s "
                        f"(nobody subscribed to {self._keys.done('*')!r})"
                    )
            try:
                payload = self._ticks.get(timeout=timeout)
            except queue.Empty:
                if starting or handler.on_quiet():
                    continue
                break
            if payload is _WAKE:  # the loop condition reads stop; the start wait reads the match
                if self._sim_seen and not self._sim_up.is_set() and not handler.on_sim_gone():
                    break
                continue
            tick = self._receive(payload)
            reply = handler.on_tick(tick, self.stats)
            if reply is None:
                continue
            if reply.ends_here:  # the simulator closes once the others answered this tick
                self.answer(tick.tick_index, LOCKSTEP_ENDS_HERE)
                break
            self.answer(tick.tick_index, reply.n_mavlink_sent)
            self.stats.ticks += 1
            self.stats.mavlink_sent += reply.n_mavlink_sent
            if reply.finished:
                break
            handler.after_answer()
        return self.stats

    def close(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
        self._matching.undeclare()
        self._pub.undeclare()


class LockstepDriver(TickHandler):
    """The companion as a lockstep participant: per tick, wait for the tick's frames, ground truth
    and MAVLink messages, set the virtual clock, run one :meth:`Companion.step`. It may start
    before the simulator (``start_timeout_s``, see :class:`LockstepParticipant`) and stops as soon
    as the simulator closes its lockstep."""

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
        start_timeout_s: float | None = None,
    ) -> None:
        if not isinstance(clock, VirtualClock):
            raise TypeError("lockstep needs a VirtualClock")
        vehicle = companion.vehicle
        try:  # fail before the first tick, not at the first tick that carries MAVLink
            vehicle.wait_received(vehicle.n_received, clock.now_s(), 0.0)
        except LinkError as exc:
            raise LockstepError(
                f"{type(vehicle).__name__} cannot be a lockstep participant: it does not "
                f"count the MAVLink messages it receives ({exc}); use the pymavlink link"
            ) from None
        self.companion = companion
        self.clock = clock
        self.timeout_s = timeout_s
        self.wait_ground_truth = wait_ground_truth and companion.ground_truth is not None
        self._gt_base = companion.ground_truth.n_received if self.wait_ground_truth else 0
        self.participant = LockstepParticipant(
            session,
            participant=participant,
            participant_id=participant_id,
            wait_s=timeout_s,
            namespace=namespace,
            start_timeout_s=start_timeout_s,
            ready=True,  # the camera, ground truth and tick subscriptions are declared by now
        )
        self._mav_base = vehicle.n_received
        self._frames_base = companion.source.n_arrived
        companion.pipeline.defer_emulated = True

    @property
    def stats(self) -> LockstepStats:
        return self.participant.stats

    def on_tick(self, tick: LockstepTick, stats: LockstepStats) -> TickReply:
        comp = self.companion
        n0 = comp.vehicle.n_sent  # replies sent while reading the tick's messages count too
        src = comp.source
        want = self._frames_base + stats.frames_expected
        if not src.wait_arrived(want, self.timeout_s):
            raise LockstepError(f"tick {tick.tick_index}: {src.n_arrived} frames arrived, expected {want}")
        if self.wait_ground_truth:
            want = self._gt_base + stats.frames_expected  # one GroundTruth per frame
            if not comp.ground_truth.wait_received(want, self.timeout_s):
                raise LockstepError(
                    f"tick {tick.tick_index}: {comp.ground_truth.n_received} ground-truth messages, expected {want} "
                    "(set lockstep.wait_ground_truth=false for a sim without ground truth)"
                )
        if tick.n_mavlink:
            want = self._mav_base + stats.mavlink_expected
            if not comp.vehicle.wait_received(want, self.clock.now_s(), self.timeout_s):
                raise LockstepError(
                    f"tick {tick.tick_index}: {comp.vehicle.n_received - self._mav_base} MAVLink messages "
                    f"received, expected {stats.mavlink_expected}"
                )
        self.clock.set_ns(tick.t_ns)
        comp.step()
        return TickReply(comp.vehicle.n_sent - n0)

    def after_answer(self) -> None:
        # a tracker job started at this tick whose result is due at a later one runs now, while
        # the simulator steps on (companion.tracker_jobs: the same flight, bit for bit)
        self.companion.pipeline.run_deferred()

    def on_quiet(self) -> bool:
        log.info("no lockstep tick for %.0f s: the sim stopped", self.timeout_s)
        return False

    def on_sim_gone(self) -> bool:
        log.info("the simulator closed its lockstep: stopping")
        return False

    def run(self, stop: threading.Event | None = None, max_ticks: int | None = None) -> LockstepStats:
        """Handle ticks until ``stop`` is set, ``max_ticks`` were handled, or the sim goes quiet."""
        return self.participant.run(self, stop, max_ticks)

    def wake(self) -> None:
        """See :meth:`LockstepParticipant.wake` (signal-handler safe)."""
        self.participant.wake()

    def close(self) -> None:
        self.participant.close()
