"""The arrival count shared by the thread-fed sources (MJPEG, zenoh): counts, waits, wakes."""

from __future__ import annotations

import threading

from companion.sources.arrivals import ArrivalCounter

WAIT_S = 10.0  # a stall guard on the waits, never a window the test depends on


def _waiter(counter: ArrivalCounter, n: int, **kw) -> tuple[threading.Thread, list[bool]]:
    out: list[bool] = []
    th = threading.Thread(target=lambda: out.append(counter.wait(n, WAIT_S, **kw)), daemon=True)
    th.start()
    return th, out


def test_counts_and_answers_without_waiting_when_enough_arrived():
    c = ArrivalCounter()
    assert c.n == 0 and c.wait(0, 0.0)
    c.arrived()
    c.arrived()
    assert c.n == 2 and c.wait(2, 0.0)
    assert not c.wait(3, 0.0)  # not yet, and no time to wait
    assert not c.wait(3, WAIT_S, ended=lambda: True)  # the source ended: no waiting either


def test_an_arrival_from_another_thread_ends_the_wait():
    c = ArrivalCounter()
    th, out = _waiter(c, 2)
    with c.cond:  # a source queues under the same (re-entrant) lock as it counts
        c.arrived()
        c.arrived()
    th.join(WAIT_S)
    assert out == [True] and c.n == 2


def test_a_wake_ends_the_wait_when_the_end_condition_holds():
    c = ArrivalCounter()
    failed = threading.Event()
    th, out = _waiter(c, 1, ended=failed.is_set)
    failed.set()
    c.wake()
    th.join(WAIT_S)
    assert out == [False] and c.n == 0
