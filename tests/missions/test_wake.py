"""The ground station's waits sleep on events (doorbell, sockets, pidfds), never on the clock."""

import sys
import threading

import pytest

from missions.drive import wait_supervised
from missions.gcs import GcsLink
from missions.launch import udp_url
from missions.procs import ChildExited, ManagedProcess, Supervisor
from missions.wake import Doorbell, Waker


class NoSleepClock:
    """Frozen at 0: a wait that sleeps on the clock, or polls it, fails the test."""

    def now_s(self) -> float:
        return 0.0

    def now_ns(self) -> int:
        return 0

    def wait_until(self, t_s: float, timeout_s: float | None = None) -> bool:
        raise AssertionError("the wait slept on the clock")


def test_doorbell_wakes_the_waker_until_drained():
    bell = Doorbell()
    try:
        waker = Waker([bell])
        assert waker.wait(0.0) == set()
        threading.Thread(target=bell.ring).start()
        assert waker.wait(60.0) == {bell.fileno()}  # woken by the ring, long before the bound
        bell.ring()  # rung twice: one drain forgets both
        waker.drain()
        assert waker.wait(0.0) == set()
        assert bell.rings == 2
    finally:
        bell.close()
    bell.ring()  # after close: a no-op, never a write to a reused descriptor
    assert bell.rings == 2


def test_wait_supervised_wakes_on_a_ring_without_the_clock():
    bell = Doorbell()
    arrived = threading.Event()

    def arrive() -> None:
        arrived.set()
        bell.ring()

    looks = []

    def predicate() -> bool:
        looks.append(arrived.is_set())
        if len(looks) == 1:  # the thing arrives after the first look: the wait must not miss its ring
            threading.Thread(target=arrive).start()
        return looks[-1]

    try:
        assert wait_supervised(Supervisor(), NoSleepClock(), predicate, 5.0, Waker([bell]))
    finally:
        bell.close()
    assert looks[0] is False and looks[-1] is True


def test_wait_supervised_wakes_on_a_child_exit(tmp_path):
    code = "import sys, time; time.sleep(0.3); sys.exit(3)"
    with Supervisor(stop_timeout_s=5.0) as sup:
        child = sup.start(ManagedProcess("crasher", [sys.executable, "-c", code], tmp_path / "c.log"))
        assert sup.exit_fds() == [child.exit_fd] and child.exit_fd is not None
        with pytest.raises(ChildExited) as err:
            wait_supervised(sup, NoSleepClock(), lambda: False, 5.0)
        assert err.value.returncode == 3
        assert sup.exit_fds() == []  # exited: nothing left to wait on


def test_gcs_sockets_wake_a_waker_until_polled():
    from pymavlink import mavutil

    gcs = GcsLink(udp_url(14960, "udpin"), udp_url(14961, "udpin"), NoSleepClock())
    peer = mavutil.mavlink_connection(udp_url(14960, "udpout"), source_system=1, source_component=1)
    try:
        waker = Waker(fds=gcs.fds)
        assert len(gcs.fds()) == 2 and waker.wait(0.0) == set()
        peer.mav.heartbeat_send(2, 3, 0, 0, 4)
        assert waker.wait(60.0) == {gcs.autopilot.fd}
        assert gcs.poll() == 1 and gcs.have_autopilot()
        assert waker.wait(0.0) == set()  # drained by poll: no busy wake-ups
    finally:
        peer.close()
        gcs.autopilot.close()
        gcs.camera.close()
