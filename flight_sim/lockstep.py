"""The sim side of the lockstep protocol (see docs/flight_sim.md, "Lockstep protocol").

Per control tick ``k`` at simulated time ``t``: the sim has already sent, on the virtual-time grid,
every telemetry message and camera frame (+ ground truth) for ``(t_prev, t]``; it publishes
``LockstepTick(k, t_ns, frames_in_tick, n_mavlink)`` where ``n_mavlink`` counts the MAVLink messages
it sent on the companion link (link 0) since the previous tick. Each participant, once it holds
those frames and messages, handles the tick, sends its MAVLink messages "at" ``t`` and answers
``LockstepDone(k, n_mavlink, participant_id)`` on ``keys().done(name)``. :meth:`Lockstep.wait`
returns, in MAVLink sequence order, exactly the messages each participant announced, once it holds
all of them; the sim applies them at ``t`` and steps on. A participant that does not answer within
the wall-clock timeout fails the run with a message naming it, the tick and what is missing.

A participant may answer its last tick "the run ends here" (``n_mavlink``
:data:`~companion.wire.LOCKSTEP_ENDS_HERE`): once every other participant answered that tick too,
:attr:`Lockstep.ended_at` is set and the sim ends its run there (no later tick is published), so
every participant's last tick is the same, and done.
"""

from __future__ import annotations

import contextlib
import logging
import os
import select
import threading
import time
from dataclasses import dataclass, field

from companion.wire import LOCKSTEP_READY_TICK, LockstepDone, LockstepTick, WireError, keys
from flight_sim.mavlink.ids import OWN_COMPONENTS, SYSTEM_ID

__all__ = ["Lockstep", "LockstepTimeout", "Participant", "parse_participant"]

log = logging.getLogger(__name__)

#: the simulated vehicle's own (system, component) pairs: its echo is not a participant's traffic
_OWN = {(SYSTEM_ID, c) for c in OWN_COMPONENTS}


class LockstepTimeout(RuntimeError):
    """A participant did not finish a tick within the wall-clock timeout."""


@dataclass(frozen=True)
class Participant:
    """A lockstep participant: its zenoh name and (optionally) its MAVLink system/component."""

    name: str
    sysid: int | None = None
    compid: int | None = None

    def owns(self, src: tuple[int, int]) -> bool:
        if self.sysid is None:
            return src not in _OWN
        return src[0] == self.sysid and (self.compid is None or src[1] == self.compid)


def parse_participant(text: str) -> Participant:
    """``NAME``, ``NAME=SYSID`` or ``NAME=SYSID:COMPID``."""
    name, _, ids = text.partition("=")
    if not name or "/" in name or "*" in name:
        raise ValueError(f"lockstep participant {text!r}: name must be non-empty without '/' or '*'")
    if not ids:
        return Participant(name)
    sys_s, _, comp_s = ids.partition(":")
    try:
        sysid = int(sys_s)
        compid = int(comp_s) if comp_s else None
    except ValueError:
        raise ValueError(
            f"lockstep participant {text!r}: expected NAME=SYSID[:COMPID] with integers"
        ) from None
    if not 1 <= sysid <= 255 or (compid is not None and not 0 <= compid <= 255):
        raise ValueError(f"lockstep participant {text!r}: ids out of range")
    return Participant(name, sysid, compid)


@dataclass
class _Inbox:
    msgs: list = field(default_factory=list)
    #: per MAVLink source (sysid, compid): the last sequence number applied
    last_seq: dict = field(default_factory=dict)

    def order(self, msgs: list) -> list:
        """Each source's messages in sequence order (mod 256 from its last applied), sources by id."""

        def key(m):
            src = (m.get_srcSystem(), m.get_srcComponent())
            last = self.last_seq.get(src)
            base = 0 if last is None else (last + 1) % 256
            return (src, (m.get_seq() - base) % 256)

        return sorted(msgs, key=key)


class Lockstep:
    """Publishes ticks and collects every participant's done + MAVLink messages for each tick."""

    def __init__(
        self,
        session,
        participants: list[Participant],
        *,
        namespace: str = "pvtpp",
        timeout_s: float = 60.0,
    ) -> None:
        import zenoh

        if len({p.name for p in participants}) != len(participants):
            raise ValueError("lockstep participant names must be unique")
        if sum(p.sysid is None for p in participants) > 1:
            raise ValueError(
                "at most one lockstep participant may be a bare NAME (it owns every MAVLink source the "
                "others do not); give the rest as NAME=SYSID[:COMPID]"
            )
        # explicit identities are matched first, the bare-name participant (if any) takes the rest
        self._match_order = sorted(participants, key=lambda p: p.sysid is None)
        self.participants = participants
        self.timeout_s = timeout_s
        self.keys = keys(namespace)
        self._session = session
        self._pub = session.declare_publisher(
            self.keys.tick, congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._cond = threading.Condition()
        # the done callback wakes :meth:`wait` through this pipe, so that it can block in one select on
        # the MAVLink socket and the pipe together (no polling between a done and its messages)
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._wake_lock = threading.Lock()  # no write to the pipe once close() has released its fds
        self._closed = False
        self._done: dict[tuple[str, int], LockstepDone] = {}
        self._ready: set[str] = set()  # the participants that said ready (a done for tick -1)
        #: the tick a participant ended the run at (its done said LOCKSTEP_ENDS_HERE), once
        #: :meth:`wait` returned that tick: the simulator publishes no later one
        self.ended_at: int | None = None
        self._errors: list[str] = []
        self._inbox = {p.name: _Inbox() for p in participants}
        self.others: list = []
        self._prefix = self.keys.done("")
        self._names = {p.name for p in participants}
        self._strangers: set[str] = set()
        self._sub = session.declare_subscriber(self.keys.done_any, self._on_done) if participants else None
        # someone subscribes to the ticks: zenoh's matching listener says so and rings the pipe
        self._listened = threading.Event()
        self._matching = self._pub.declare_matching_listener(self._on_matching)

    @property
    def wake_fd(self) -> int:
        """The write end of the pipe the waits sleep on: ``signal.set_wakeup_fd`` it in the main
        thread, so that a SIGINT delivered to one of zenoh's threads still ends a wait at once."""
        return self._wake_w

    # zenoh callback thread
    def _on_matching(self, status) -> None:
        if status.matching:
            self._listened.set()
        else:
            self._listened.clear()
        self._wake()

    # zenoh callback thread
    def _on_done(self, sample) -> None:
        name = str(sample.key_expr)[len(self._prefix) :]
        try:
            done = LockstepDone.unpack(sample.payload.to_bytes())
        except WireError as exc:
            with self._cond:
                self._errors.append(f"participant {name!r}: {exc}")
                self._cond.notify_all()
            self._wake()
            return
        if name not in self._names:
            if name not in self._strangers:
                self._strangers.add(name)
                log.warning("lockstep: done from undeclared participant %r ignored", name)
            return
        with self._cond:
            if done.tick_index == LOCKSTEP_READY_TICK:
                self._ready.add(name)
            else:
                self._done[(name, done.tick_index)] = done
            self._cond.notify_all()
        self._wake()

    def _wake(self) -> None:
        with self._wake_lock:
            if self._closed:
                return
            with contextlib.suppress(BlockingIOError):  # the pipe is full: a wake-up is pending anyway
                os.write(self._wake_w, b"\0")

    def _drain_wakes(self) -> None:
        try:
            while os.read(self._wake_r, 4096):
                pass
        except (BlockingIOError, OSError):
            pass

    def wait_for_participants(
        self, timeout_s: float | None = None, peers_grace_s: float = 10.0, declare_grace_s: float = 0.2
    ) -> None:
        """Block until the participants are there, before anything of tick 0 goes out.

        Required: someone subscribes to the tick key (within ``timeout_s``, else
        :class:`LockstepTimeout`). Then it starts as soon as every participant has said ready
        (a :class:`LockstepDone` for :data:`~companion.wire.LOCKSTEP_READY_TICK`: its subscriptions
        are declared, and they reached us before its ready did). A participant that never says
        ready (one written before the ready) is waited for as before: up to ``peers_grace_s`` until
        as many zenoh peer sessions are connected as there are participants (each normally has its
        own session, so one that connects a little later than the first does not miss frame 0),
        then ``declare_grace_s`` more for the declarations to propagate.
        """
        if not self.participants:
            return
        limit = self.timeout_s if timeout_s is None else timeout_s
        t_end = time.monotonic() + limit
        while not self._listened.is_set():
            remaining = t_end - time.monotonic()
            if remaining <= 0:
                names = ", ".join(p.name for p in self.participants)
                raise LockstepTimeout(
                    f"no lockstep participant subscribed to {self.keys.tick!r} within {limit:.0f} s "
                    f"(expected: {names})"
                )
            select.select([self._wake_r], [], [], remaining)  # the matching listener rings it
            self._drain_wakes()
        want = len(self.participants)
        t_grace = time.monotonic() + min(peers_grace_s, limit)
        t_start: float | None = None  # without every ready: when the old start-up rule lets us go
        while not self._all_ready():
            now = time.monotonic()
            if t_start is None:
                n = self._n_peers()
                if n >= want or now > t_grace:
                    if n < want:
                        log.warning(
                            "lockstep: %d zenoh peer(s) connected for %d participants; starting anyway",
                            n,
                            want,
                        )
                    t_start = now + declare_grace_s
            if t_start is not None and now >= t_start:
                with self._cond:
                    silent = sorted(p.name for p in self.participants if p.name not in self._ready)
                log.info("lockstep: starting without a ready from %s", ", ".join(silent))
                break
            # a ready rings the pipe; zenoh has no event for a new peer session: look every 10 ms
            timeout = 0.01 if t_start is None else t_start - now
            select.select([self._wake_r], [], [], timeout)
            self._drain_wakes()

    def _all_ready(self) -> bool:
        with self._cond:
            return all(p.name in self._ready for p in self.participants)

    def _n_peers(self) -> int:
        try:
            return len(list(self._session.info.peers_zid()))
        except (AttributeError, RuntimeError):
            return len(self.participants)  # cannot tell: do not wait

    def publish_tick(self, tick: LockstepTick) -> None:
        self._pub.put(tick.pack())

    def sort_incoming(self, msgs: list) -> None:
        for m in msgs:
            src = (m.get_srcSystem(), m.get_srcComponent())
            for p in self._match_order:
                if p.owns(src):
                    self._inbox[p.name].msgs.append(m)
                    break
            else:
                self.others.append(m)

    def wait(self, tick_index: int, link) -> list:
        """Messages of every participant for ``tick_index`` in (participant, sequence) order."""
        if not self.participants:
            return []
        t_end = time.monotonic() + self.timeout_s
        while True:
            with self._cond:
                if self._errors:
                    raise LockstepTimeout("; ".join(self._errors))
                missing = []
                for p in self.participants:
                    d = self._done.get((p.name, tick_index))
                    have = len(self._inbox[p.name].msgs)
                    if d is None:
                        missing.append(
                            f"{p.name}: no done for tick {tick_index} ({have} MAVLink messages so far)"
                        )
                    elif not d.ends_here and have < d.n_mavlink:
                        missing.append(
                            f"{p.name}: {have} of {d.n_mavlink} MAVLink messages for tick {tick_index}"
                        )
                if not missing:
                    break
            remaining = t_end - time.monotonic()
            if remaining <= 0:
                raise LockstepTimeout(f"lockstep stalled after {self.timeout_s:.0f} s: " + "; ".join(missing))
            # sleep until MAVLink bytes or a done arrive (a done that came since the check above has
            # already written to the pipe, so this returns at once)
            fd = link.fileno()
            if fd is None:  # a link without a descriptor to wait on: look at it every 0.5 ms
                select.select([self._wake_r], [], [], min(remaining, 0.0005))
            else:
                select.select([self._wake_r, fd], [], [], remaining)
            self._drain_wakes()
            self.sort_incoming(link.poll())
        out = []
        for p in self.participants:
            with self._cond:
                d = self._done.pop((p.name, tick_index))
            if d.ends_here:  # nothing sent at it; the run ends at this tick
                log.info("lockstep: %s ends the run at tick %d", p.name, tick_index)
                self.ended_at = tick_index
                continue
            inbox = self._inbox[p.name]
            # messages from one source arrive in order over loopback UDP: the first n are this tick's
            take, rest = inbox.msgs[: d.n_mavlink], inbox.msgs[d.n_mavlink :]
            if rest:
                log.warning(
                    "%s sent %d more MAVLink messages than announced for tick %d",
                    p.name,
                    len(rest),
                    tick_index,
                )
            take = inbox.order(take)
            inbox.msgs = rest
            for m in take:
                inbox.last_seq[(m.get_srcSystem(), m.get_srcComponent())] = m.get_seq()
            out.extend(take)
        return out

    def close(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
        self._matching.undeclare()
        self._pub.undeclare()
        with self._wake_lock:
            if not self._closed:
                self._closed = True
                os.close(self._wake_r)
                os.close(self._wake_w)
