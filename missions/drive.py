"""What drives the mission's :class:`~missions.flight.Flight`: a real-time loop, or the simulator's
lockstep ticks (the ground station is the lockstep participant ``mission``).

The wall clock (an injected :class:`~pvtpp.clock.Clock`) only bounds the waits, so a stuck child
fails the mission instead of hanging it; every wait keeps checking the children.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from companion.lockstep import LockstepError, LockstepParticipant, LockstepStats, TickHandler, TickReply
from companion.wire import LockstepTick
from missions.flight import Flight
from missions.gcs import MissionError
from missions.launch import RunnerOptions
from missions.procs import Supervisor
from pvtpp.clock import Clock

__all__ = [
    "MISSION_PARTICIPANT",
    "MISSION_PARTICIPANT_ID",
    "fly_lockstep",
    "fly_realtime",
    "mission_participant",
    "require",
    "wait_supervised",
]

log = logging.getLogger(__name__)

MISSION_PARTICIPANT = "mission"
MISSION_PARTICIPANT_ID = 2
_TICK_WAIT_S = 0.05  # wall: how often the children are checked while no tick comes
_CHECK_EVERY_S = 0.02  # wall: how often wait_supervised checks the children (a crash is seen this late)
_RECHECK_S = 0.0005  # wall: how often wait_supervised looks at its predicate


def wait_supervised(sup: Supervisor, clock: Clock, predicate: Callable[[], bool], timeout_s: float) -> bool:
    """Wall-bounded wait that keeps checking the children (supervision only, not mission time);
    False on timeout. The predicate is cheap and looked at often (what it waits for arrives on
    other threads or sockets); the children, whose check costs system calls, every
    :data:`_CHECK_EVERY_S` only."""
    now = clock.now_s()
    t_end = now + timeout_s
    next_check = now
    while not predicate():
        now = clock.now_s()
        if now >= next_check:
            sup.check()
            next_check = now + _CHECK_EVERY_S
        if now > t_end:
            return False
        clock.wait_until(now + _RECHECK_S)
    return True


def require(
    sup: Supervisor,
    clock: Clock,
    what: str,
    predicate: Callable[[], bool],
    timeout_s: float,
    phase: str = "start",
) -> None:
    """:func:`wait_supervised` that fails the mission on timeout."""
    if not wait_supervised(sup, clock, predicate, timeout_s):
        raise MissionError(f"{what} (waited {timeout_s:.0f} s, phase {phase})")


def fly_realtime(flight: Flight) -> None:
    clock = flight.clock
    while True:
        flight.gcs.poll()
        if not flight.step(flight.rec.sim_time_s()):
            break
        flight.flush_camera()
        clock.wait_until(clock.now_s() + 0.002)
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


class _GroundStationTicks(TickHandler):
    """Per tick: wait for the tick's ground truth, step the flight, send the camera commands at
    whole simulated seconds (after the companion's camera heartbeat of that second), heartbeat."""

    def __init__(self, flight: Flight, opts: RunnerOptions) -> None:
        self.flight = flight
        self.opts = opts
        self._prev_ns: int | None = None
        self._last_wall = flight.clock.now_s()

    def _require(self, what: str, predicate: Callable[[], bool], timeout_s: float) -> None:
        fl = self.flight
        require(fl.sup, fl.clock, what, predicate, timeout_s, fl.state.phase.value)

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
        return TickReply(0, finished=not going)

    def _camera_sync(self, tick: LockstepTick) -> None:
        """The companion's camera heartbeat for this whole second ends its step: after it, anything
        we send is handled at its next tick."""
        fl, gcs, opts = self.flight, self.flight.gcs, self.opts
        want = tick.t_ns // 1_000_000_000 + 1

        def heartbeat_in() -> bool:
            gcs.poll()
            return gcs.camera_heartbeats >= want

        if not wait_supervised(fl.sup, fl.clock, heartbeat_in, opts.camera_sync_timeout_s):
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
