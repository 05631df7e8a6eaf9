"""What drives the mission's :class:`~missions.flight.Flight`: a real-time loop, or the simulator's
lockstep ticks (the ground station is the lockstep participant ``mission``).

The wall clock (an injected :class:`~pvtpp.clock.Clock`) only bounds the waits, so a stuck child
fails the mission instead of hanging it; every wait keeps checking the children.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

from companion.lockstep import LockstepError, LockstepParticipant, LockstepStats, TickHandler, TickReply
from companion.wire import LockstepTick
from missions.flight import Flight
from missions.gcs import MissionError
from missions.launch import RunnerOptions
from missions.procs import Supervisor
from missions.wake import Doorbell, Waker
from pvtpp.clock import Clock

__all__ = [
    "MISSION_PARTICIPANT",
    "MISSION_PARTICIPANT_ID",
    "flight_waker",
    "fly_lockstep",
    "fly_realtime",
    "mission_participant",
    "require",
    "wait_sim_lockstep",
    "wait_supervised",
]

log = logging.getLogger(__name__)

MISSION_PARTICIPANT = "mission"
MISSION_PARTICIPANT_ID = 2
_TICK_WAIT_S = 0.05  # wall: how often the children are checked while no tick comes
_CHECK_EVERY_S = 0.02  # wall: the bound of one wait (a child's fatal log line is seen this late)


def flight_waker(flight: Flight, *, truth: bool, mavlink: bool) -> Waker:
    """What one of the flight's waits sleeps on, besides the children's exits: the recorder's
    doorbell (ground truth, frame headers) and/or the GCS sockets (MAVLink). Only a wait whose
    predicate drains the links (``gcs.poll()``) may sleep on their sockets: a datagram nobody
    reads keeps its socket readable."""
    gcs, sup = flight.gcs, flight.sup
    bells = [flight.rec.doorbell] if truth else []
    if mavlink:
        return Waker(bells, lambda: [*gcs.fds(), *sup.exit_fds()])
    return Waker(bells, sup.exit_fds)


def wait_supervised(
    sup: Supervisor,
    clock: Clock,
    predicate: Callable[[], bool],
    timeout_s: float,
    waker: Waker | None = None,
) -> bool:
    """Wall-bounded wait that keeps checking the children (supervision only, not mission time);
    False on timeout. It sleeps on ``waker`` (default: the children's exits only) and looks at the
    predicate each time something arrived; the children, whose check costs system calls, are
    checked on an exit and every :data:`_CHECK_EVERY_S` at most."""
    waker = waker or Waker(fds=sup.exit_fds)
    now = clock.now_s()
    t_end = now + timeout_s
    next_check = now
    while True:
        waker.drain()  # before the look: a ring after it wakes the wait below
        if predicate():
            return True
        now = clock.now_s()
        if now >= next_check:
            sup.check()
            next_check = now + _CHECK_EVERY_S
        if now > t_end:
            return False
        ready = waker.wait(min(t_end - now, _CHECK_EVERY_S))
        if not ready or not ready.isdisjoint(sup.exit_fds()):
            next_check = -math.inf  # a quiet bound, or a child exited: check the children now


def require(
    sup: Supervisor,
    clock: Clock,
    what: str,
    predicate: Callable[[], bool],
    timeout_s: float,
    phase: str = "start",
    waker: Waker | None = None,
) -> None:
    """:func:`wait_supervised` that fails the mission on timeout."""
    if not wait_supervised(sup, clock, predicate, timeout_s, waker):
        raise MissionError(f"{what} (waited {timeout_s:.0f} s, phase {phase})")


def fly_realtime(flight: Flight) -> None:
    """One step per arrival (ground truth, a MAVLink message, a child's exit), and at least every
    :data:`_CHECK_EVERY_S` (the wall-clock timeouts and heartbeats)."""
    waker = flight_waker(flight, truth=True, mavlink=True)
    while True:
        waker.drain()
        flight.gcs.poll()
        if not flight.step(flight.rec.sim_time_s()):
            break
        flight.flush_camera()
        waker.wait(_CHECK_EVERY_S)
    flight.flush_camera()


def mission_participant(session: Any) -> LockstepParticipant:
    """The ground station's place in the lockstep: its done publisher only, so the simulator sees
    it; it listens to the ticks once the simulator has started (:func:`fly_lockstep`)."""
    return LockstepParticipant(
        session,
        participant=MISSION_PARTICIPANT,
        participant_id=MISSION_PARTICIPANT_ID,
        wait_s=_TICK_WAIT_S,
        listen=False,
    )


def wait_sim_lockstep(
    sup: Supervisor, clock: Clock, participant: LockstepParticipant, timeout_s: float
) -> None:
    """Wait until the simulator's lockstep listens to our done (woken by zenoh's matching listener,
    and by the children's exits); a :class:`MissionError` after ``timeout_s`` wall seconds."""
    bell = Doorbell()
    participant.watch_sim(lambda _listening: bell.ring())
    try:
        require(
            sup,
            clock,
            "the simulator's lockstep did not come up on zenoh",
            lambda: participant.sim_listening,
            timeout_s,
            waker=Waker([bell], sup.exit_fds),
        )
    finally:
        bell.close()
    # the recorder's frame and ground-truth subscriptions were declared on this session before:
    # the simulator holds tick 0 until every participant is ready, and no longer than that
    participant.say_ready()


class _GroundStationTicks(TickHandler):
    """Per tick: wait for the tick's ground truth, step the flight, send the camera commands at
    whole simulated seconds (after the companion's camera heartbeat of that second), heartbeat."""

    def __init__(self, flight: Flight, opts: RunnerOptions) -> None:
        self.flight = flight
        self.opts = opts
        self._prev_ns: int | None = None
        self._last_wall = flight.clock.now_s()
        self._truth_waker = flight_waker(flight, truth=True, mavlink=False)
        self._mavlink_waker = flight_waker(flight, truth=False, mavlink=True)

    def _require(self, what: str, predicate: Callable[[], bool], timeout_s: float) -> None:
        """A wait for ground truth (its predicate does not read the links)."""
        fl = self.flight
        require(fl.sup, fl.clock, what, predicate, timeout_s, fl.state.phase.value, self._truth_waker)

    def on_quiet(self) -> bool:
        fl = self.flight
        fl.sup.check()
        if fl.clock.now_s() - self._last_wall > self.opts.stall_timeout_s:
            raise MissionError(
                f"no lockstep tick for {self.opts.stall_timeout_s:.0f} s (phase {fl.state.phase.value})"
            )
        return True

    def on_tick(self, tick: LockstepTick, stats: LockstepStats) -> TickReply | None:
        fl, gcs, opts = self.flight, self.flight.gcs, self.opts
        self._last_wall = fl.clock.now_s()
        fl.rec.note_tick(tick.tick_index, tick.t_ns)
        if tick.tick_index == 0:
            self._prev_ns = tick.t_ns
            return None  # answered before listening (see fly_lockstep)
        if self._prev_ns is not None and tick.frames_in_tick:
            lo = self._prev_ns
            self._require(
                f"tick {tick.tick_index}: ground truth missing",
                lambda: fl.rec.count_frames(lo, tick.t_ns) >= tick.frames_in_tick,
                opts.stall_timeout_s,
            )
        self._prev_ns = tick.t_ns
        gcs.poll()
        going = fl.step(tick.t_ns / 1e9, tick.tick_index, tick.t_ns)
        if tick.t_ns % 1_000_000_000 == 0:
            if fl.camera_sync_due(tick.t_ns):
                self._camera_sync(tick)
                fl.flush_camera()
            gcs.heartbeat()
        if going:
            return TickReply(0)
        # the last tick is left unanswered: the simulator stops at it for the companion too, so
        # both runs of one mission end at the same tick however fast the teardown goes. Each child
        # may leave as soon as the answer is out, before the teardown starts: that is no crash
        fl.sup.expect_exits()
        return TickReply(finished=True, ends_here=True)

    def _camera_sync(self, tick: LockstepTick) -> None:
        """The companion's camera heartbeat for this whole second ends its step: after it, anything
        we send is handled at its next tick."""
        fl, gcs, opts = self.flight, self.flight.gcs, self.opts
        want = tick.t_ns // 1_000_000_000 + 1

        def heartbeat_in() -> bool:
            gcs.poll()
            return gcs.camera_heartbeats >= want

        if not wait_supervised(
            fl.sup, fl.clock, heartbeat_in, opts.camera_sync_timeout_s, self._mavlink_waker
        ):
            # the companion's clock runs on our ticks, so its heartbeat should be here; go on
            # rather than stall the run (the companion gives up after its own lockstep timeout),
            # and say that this run may not repeat exactly
            fl.state.sync_fallbacks += 1
            log.warning(
                "tick %d: no camera heartbeat for t=%d s within %.1f s (have %d); sending anyway",
                tick.tick_index,
                want - 1,
                opts.camera_sync_timeout_s,
                gcs.camera_heartbeats,
            )


def fly_lockstep(flight: Flight, participant: LockstepParticipant, opts: RunnerOptions) -> None:
    """Take part in the simulator's lockstep (see :class:`~missions.flight.Flight`)."""
    gcs = flight.gcs
    gcs.auto_heartbeat = False
    try:
        # the simulator starts ticking as soon as anyone listens to the tick key, and the companion
        # must hear tick 0: so listen only once the simulator has started, which its first frame's
        # ground truth (published before tick 0) shows
        require(
            flight.sup,
            flight.clock,
            "the simulator did not start (no ground truth on zenoh)",
            lambda: (gcs.poll() or True) and flight.rec.n_ground_truth > 0,
            opts.connect_timeout_s,
            flight.state.phase.value,
            flight_waker(flight, truth=True, mavlink=True),
        )
        participant.listen()
        # tick 0 may have gone out before we listened; nothing is ever sent at tick 0, so answer it now
        participant.answer(0)
        try:
            participant.run(_GroundStationTicks(flight, opts))
        except LockstepError as exc:
            raise MissionError(f"lockstep: {exc} (phase {flight.state.phase.value})") from exc
    finally:
        participant.close()
