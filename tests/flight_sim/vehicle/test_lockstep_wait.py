"""The simulator's lockstep wait sleeps until a done or MAVLink bytes arrive (no polling loop).

A fake zenoh session and a fake link stand in for the wire: the tests deliver a participant's done
(through the subscriber callback, as zenoh's thread would) and its MAVLink datagram (bytes on a
socket the link reads) and check what :meth:`Lockstep.wait` returns and how it waited.
"""

from __future__ import annotations

import socket
import threading
from dataclasses import dataclass

import pytest

from companion.wire import LockstepDone, keys
from flight_sim.lockstep import Lockstep, LockstepTimeout, Participant

BOUND_S = 20.0  # a hang fails the test instead of blocking the suite (not a timing window)


@dataclass(frozen=True)
class _Matching:
    matching: bool


class _Declared:
    def __init__(self, matching: bool = True) -> None:
        self.matching_status = _Matching(matching)
        self.sent: list[bytes] = []
        self.listeners: list = []

    def put(self, payload: bytes) -> None:
        self.sent.append(payload)

    def undeclare(self) -> None:
        pass

    def declare_matching_listener(self, callback):
        """As zenoh 1.x: the current status first, then each change (see :meth:`set_matching`)."""
        self.listeners.append(callback)
        callback(self.matching_status)
        return _Declared()

    def set_matching(self, matching: bool) -> None:
        self.matching_status = _Matching(matching)
        for cb in self.listeners:
            cb(self.matching_status)


class FakeSession:
    def __init__(self, tick_matching: bool = True) -> None:
        self.callbacks = []
        self.tick_matching = tick_matching
        self.publishers: list[_Declared] = []

    def declare_publisher(self, key, congestion_control=None):
        self.publishers.append(_Declared(self.tick_matching))
        return self.publishers[-1]

    def declare_subscriber(self, key, callback):
        self.callbacks.append(callback)
        return _Declared()


@dataclass
class _Payload:
    data: bytes

    def to_bytes(self) -> bytes:
        return self.data


@dataclass
class _Sample:
    key_expr: str
    payload: _Payload


@dataclass(frozen=True)
class Msg:
    seq: int
    sysid: int = 1
    compid: int = 191

    def get_srcSystem(self) -> int:
        return self.sysid

    def get_srcComponent(self) -> int:
        return self.compid

    def get_seq(self) -> int:
        return self.seq


class FakeLink:
    """A MAVLink link whose socket carries one byte per message; ``poll`` returns the messages whose
    bytes have arrived, and records the timeout it was asked to wait."""

    def __init__(self) -> None:
        self._rx, self._tx = socket.socketpair()
        self._rx.setblocking(False)
        self._queued: list[Msg] = []
        self._lock = threading.Lock()
        self.poll_timeouts: list[float] = []

    def send(self, msg: Msg) -> None:
        with self._lock:
            self._queued.append(msg)
        self._tx.send(b"m")

    def fileno(self) -> int:
        return self._rx.fileno()

    def poll(self, timeout_s: float = 0.0) -> list:
        self.poll_timeouts.append(timeout_s)
        try:
            n = len(self._rx.recv(4096))
        except BlockingIOError:
            n = 0
        with self._lock:
            out, self._queued = self._queued[:n], self._queued[n:]
        return out

    def close(self) -> None:
        self._rx.close()
        self._tx.close()


def _done(session: FakeSession, name: str, tick: int, n_mavlink: int) -> None:
    sample = _Sample(keys().done(name), _Payload(LockstepDone(tick, n_mavlink, 1).pack()))
    for cb in session.callbacks:
        cb(sample)


def _wait_in_thread(lockstep: Lockstep, tick: int, link: FakeLink) -> tuple[threading.Thread, list]:
    result: list = []
    th = threading.Thread(target=lambda: result.append(lockstep.wait(tick, link)), daemon=True)
    th.start()
    return th, result


def test_wait_sleeps_until_the_done_and_its_messages_arrive():
    session, link = FakeSession(), FakeLink()
    lockstep = Lockstep(session, [Participant("companion", 1, 191)], timeout_s=BOUND_S)
    try:
        th, result = _wait_in_thread(lockstep, 0, link)
        link.send(Msg(5))
        _done(session, "companion", 0, 1)
        th.join(BOUND_S)
        assert not th.is_alive()
        assert result == [[Msg(5)]]
        # woken by the datagram and by the done, never a timed poll of the link: one look per wake
        # (two events; a wake whose event the previous look already took is the scheduler's, so
        # one more is allowed; a loop that polls on a timer looks far more often)
        assert link.poll_timeouts and all(t == 0.0 for t in link.poll_timeouts)
        assert len(link.poll_timeouts) <= 3
    finally:
        lockstep.close()
        link.close()


def test_a_done_ahead_of_its_messages_waits_for_them():
    session, link = FakeSession(), FakeLink()
    lockstep = Lockstep(session, [Participant("companion", 1, 191)], timeout_s=BOUND_S)
    try:
        _done(session, "companion", 3, 2)  # announced two messages, none here yet
        th, result = _wait_in_thread(lockstep, 3, link)
        link.send(Msg(8))
        link.send(Msg(7))
        th.join(BOUND_S)
        assert not th.is_alive()
        assert result == [[Msg(7), Msg(8)]]  # in sequence order
        assert all(t == 0.0 for t in link.poll_timeouts)
    finally:
        lockstep.close()
        link.close()


def test_a_participant_ends_the_run_at_a_tick_once_the_others_answered_it():
    """The mission's ground station answers its last tick "the run ends here": the wait still
    holds that tick until the companion's done and messages are in (its last tick is done before
    the simulator closes), then says the run ended there."""
    from companion.wire import LOCKSTEP_ENDS_HERE

    session, link = FakeSession(), FakeLink()
    lockstep = Lockstep(
        session, [Participant("companion", 1, 191), Participant("mission", 245, 190)], timeout_s=BOUND_S
    )
    try:
        _done(session, "mission", 7, LOCKSTEP_ENDS_HERE)  # not a count of messages to wait for
        th, result = _wait_in_thread(lockstep, 7, link)
        th.join(0.2)
        assert th.is_alive() and lockstep.ended_at is None  # the companion has not answered yet
        link.send(Msg(4))
        _done(session, "companion", 7, 1)
        th.join(BOUND_S)
        assert not th.is_alive()
        assert result == [[Msg(4)]] and lockstep.ended_at == 7
    finally:
        lockstep.close()
        link.close()


def test_a_done_after_close_is_ignored():
    session = FakeSession()
    lockstep = Lockstep(session, [Participant("companion", 1, 191)], timeout_s=BOUND_S)
    lockstep.close()
    lockstep.close()  # twice is fine
    _done(session, "companion", 0, 0)  # zenoh's thread may still deliver one: no write to a closed pipe


class _WorldThatProbes:
    """Stands in for the World: when the server builds its textures, it looks whether the server's
    zenoh endpoint already accepts connections."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.listening_when_built: bool | None = None

    @property
    def renderer(self):
        try:
            socket.create_connection(("127.0.0.1", self.port), timeout=BOUND_S).close()
            self.listening_when_built = True
        except OSError:
            self.listening_when_built = False
        return None


def test_the_server_listens_before_it_builds_its_textures():
    """A mission starts the companion once the simulator's lockstep is on zenoh: the texture build
    comes after, so the companion's start-up overlaps it."""
    from flight_sim.serve import ServeConfig, SimServer

    port = 27451
    world = _WorldThatProbes(port)
    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v0",
            mode="lockstep",
            mavlink=("udpout:127.0.0.1:27450",),
            zenoh_listen=(f"tcp/127.0.0.1:{port}",),
            participants=("companion",),
        ),
        world=world,
    )
    srv.close()
    assert world.listening_when_built is True


def test_the_start_waits_on_zenohs_matching_listener_for_a_tick_subscriber():
    """No 10 ms polling of the matching status: the listener's report ends the wait."""
    session = FakeSession(tick_matching=False)
    lockstep = Lockstep(session, [Participant("companion", 1, 191)], timeout_s=BOUND_S)
    with pytest.raises(LockstepTimeout, match="no lockstep participant subscribed"):
        lockstep.wait_for_participants(timeout_s=0.01, peers_grace_s=0.0)
    (tick_pub,) = session.publishers
    th = threading.Thread(target=lockstep.wait_for_participants, kwargs={"peers_grace_s": 0.0}, daemon=True)
    th.start()
    tick_pub.set_matching(True)  # a participant subscribed to the ticks
    th.join(timeout=BOUND_S)  # a bound for a broken wait, not a timing window
    assert not th.is_alive()
    lockstep.close()


def _no_fixed_waits(monkeypatch, lockstep: Lockstep) -> None:
    """No sleep, and never as many peer sessions as participants: only the readies can end the start."""
    import flight_sim.lockstep as mod

    def no_sleep(s):
        raise AssertionError(f"a fixed sleep of {s} s in the lockstep start")

    monkeypatch.setattr(mod.time, "sleep", no_sleep)
    monkeypatch.setattr(lockstep, "_n_peers", lambda: 0)


def test_the_start_goes_at_once_when_every_participant_said_ready(monkeypatch):
    """Before: the start polled the peer count every 10 ms, then slept 0.2 s whatever happened."""
    from companion.wire import LOCKSTEP_READY_TICK

    session = FakeSession()
    lockstep = Lockstep(
        session, [Participant("companion"), Participant("mission", 255, 190)], timeout_s=BOUND_S
    )
    _no_fixed_waits(monkeypatch, lockstep)
    try:
        started: list = []

        def start() -> None:
            lockstep.wait_for_participants(peers_grace_s=10 * BOUND_S)
            started.append(True)

        th = threading.Thread(target=start, daemon=True)
        th.start()
        _done(session, "mission", LOCKSTEP_READY_TICK, 0)
        _done(session, "companion", LOCKSTEP_READY_TICK, 0)  # the last ready rings the wait awake
        th.join(BOUND_S)  # a bound for a broken wait (the peer grace is 200 s), not a timing window
        assert started == [True]
        # a ready is no done: tick 0 still waits for each participant's done
        link = FakeLink()
        try:
            th, result = _wait_in_thread(lockstep, 0, link)
            _done(session, "companion", 0, 0)
            _done(session, "mission", 0, 0)
            th.join(BOUND_S)
            assert result == [[]]
        finally:
            link.close()
    finally:
        lockstep.close()


def test_a_participant_that_never_says_ready_starts_by_the_old_rule(caplog):
    session = FakeSession()
    lockstep = Lockstep(session, [Participant("companion")], timeout_s=BOUND_S)
    lockstep._n_peers = lambda: 1  # its peer session is connected
    try:
        with caplog.at_level("INFO", logger="flight_sim.lockstep"):
            lockstep.wait_for_participants(declare_grace_s=0.0)
        assert "starting without a ready from companion" in caplog.text
    finally:
        lockstep.close()
