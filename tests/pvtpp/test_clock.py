import threading
import time

import pytest

from pvtpp.clock import Clock, MonotonicClock, VirtualClock


def test_virtual_clock_never_moves_by_itself():
    c = VirtualClock()
    t0 = c.now_ns()
    time.sleep(0.05)
    assert c.now_ns() == t0 == 0
    assert c.wait_until(0.001, timeout_s=0.05) is False
    assert c.now_ns() == 0


def test_virtual_clock_advances_exactly_in_integer_ns():
    c = VirtualClock()
    for _ in range(30_000):
        c.advance_ns(33_333_333)
    assert c.now_ns() == 30_000 * 33_333_333
    c.set_s(2000.0)
    assert c.now_s() == 2000.0
    with pytest.raises(ValueError, match="back"):
        c.set_s(1.0)
    with pytest.raises(ValueError, match="back"):
        c.advance_ns(-1)


def test_virtual_clock_wait_is_released_by_another_thread():
    c = VirtualClock()
    got = []
    th = threading.Thread(target=lambda: got.append(c.wait_until(1.0, timeout_s=5)))
    th.start()
    time.sleep(0.02)
    assert th.is_alive()
    c.advance_s(0.5)
    time.sleep(0.02)
    assert th.is_alive()
    c.advance_s(0.5)
    th.join(2)
    assert got == [True]


def test_monotonic_clock_moves_and_waits():
    c = MonotonicClock()
    assert isinstance(c, Clock) and isinstance(VirtualClock(), Clock)
    a = c.now_s()
    assert c.wait_until(a + 0.02)
    assert c.now_s() >= a + 0.02
    assert c.wait_until(a + 10.0, timeout_s=0.01) is False
