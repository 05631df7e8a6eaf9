import os
import sys
from pathlib import Path

import pytest

from missions.procs import ChildExited, ManagedProcess, Supervisor, wait_until

CLEAN = """
import signal, sys, time
def stop(*a):
    print("clean stop", flush=True); sys.exit(0)
signal.signal(signal.SIGINT, stop)
print("ready", flush=True)
while True: time.sleep(0.01)
"""

STUBBORN = """
import signal, time
def note(signum, frame):
    print("ignored", signal.Signals(signum).name, flush=True)
signal.signal(signal.SIGINT, note)
signal.signal(signal.SIGTERM, note)
print("ready", flush=True)
while True: time.sleep(0.01)
"""

CRASH = """
import sys, time
print("about to fail", flush=True)
time.sleep(0.2)
sys.exit(3)
"""

PARENT_OF_GRANDCHILD = """
import signal, subprocess, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
child = subprocess.Popen([sys.executable, "-c", "import signal,time; signal.signal(signal.SIGINT, signal.SIG_IGN); time.sleep(60)"])
print(child.pid, flush=True)
while True: time.sleep(0.01)
"""


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie still answers kill(0); check its state
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def _start(tmp_path, name, code):
    p = ManagedProcess(name, [sys.executable, "-c", code], tmp_path / f"{name}.log").start()
    assert wait_until(lambda: p.log_tail() != "", 10.0), f"{name} printed nothing"
    return p


def test_clean_stop_with_sigint(tmp_path):
    p = _start(tmp_path, "clean", CLEAN)
    res = p.stop(timeout_s=5.0)
    assert res.how == "sigint" and res.returncode == 0 and not res.unexpected
    assert "clean stop" in p.log_tail()
    assert not _alive(p.pid)


def test_stubborn_child_is_killed_after_timeouts(tmp_path):
    p = _start(tmp_path, "stubborn", STUBBORN)
    # each stage waits timeout_s; the child must get the CPU within it to print its note (0.3 s was
    # too short on a loaded 2-core machine: SIGKILL came before "ignored SIGTERM" was written)
    res = p.stop(timeout_s=1.5)
    assert res.how == "sigkill" and res.returncode == -9
    # the escalation went SIGINT, then SIGTERM (each waited for), then SIGKILL
    notes = [ln for ln in p.log_tail().splitlines() if ln.startswith("ignored")]
    assert notes == ["ignored SIGINT", "ignored SIGTERM"], p.log_tail()
    assert not _alive(p.pid)


def test_crash_is_detected_and_reported(tmp_path):
    sup = Supervisor(stop_timeout_s=1.0)
    with sup:
        sup.start(ManagedProcess("companion", [sys.executable, "-c", CRASH], tmp_path / "c.log"))
        sup.check()  # still running
        with pytest.raises(ChildExited) as exc:
            assert wait_until(lambda: sup.children[0].poll() is not None, 10.0)
            sup.check()
    assert exc.value.name == "companion" and exc.value.returncode == 3
    assert "about to fail" in exc.value.log_tail
    assert exc.value.last_line == "about to fail"  # the mission's failure message
    assert ChildExited("x", 1, "\n  first\n  last words  \n\n").last_line == "last words"
    assert ChildExited("x", 1, "").last_line == ""
    res = sup.children[0].result
    assert res is not None and res.unexpected and res.how == "exited"


def test_no_orphans_grandchildren_are_stopped_too(tmp_path):
    p = _start(tmp_path, "parent", PARENT_OF_GRANDCHILD)
    assert wait_until(lambda: p.log_tail().strip().isdigit(), 10.0)
    grandchild = int(p.log_tail().strip())
    assert _alive(grandchild)
    p.stop(timeout_s=0.3)
    assert wait_until(lambda: not _alive(grandchild), 5.0), "grandchild survived its parent's stop"


def test_supervisor_stops_everything_on_an_exception(tmp_path):
    with pytest.raises(KeyboardInterrupt), Supervisor(stop_timeout_s=0.3) as sup:
        a = sup.start(ManagedProcess("a", [sys.executable, "-c", CLEAN], tmp_path / "a.log"))
        b = sup.start(ManagedProcess("b", [sys.executable, "-c", STUBBORN], tmp_path / "b.log"))
        assert wait_until(lambda: "ready" in a.log_tail() and "ready" in b.log_tail(), 10.0)
        raise KeyboardInterrupt  # what Ctrl-C does inside the runner
    assert not _alive(a.pid) and not _alive(b.pid)
    assert a.result.how == "sigint" and b.result.how == "sigkill"


EXIT_ON_FILE = """
import os, sys, time
print("ready", flush=True)
while not os.path.exists(sys.argv[1]): time.sleep(0.01)
"""

NOISY_AFTER_FATAL = """
import time
print("boom: cannot start", flush=True)
print("x" * 50000, flush=True)
print("ready", flush=True)
while True: time.sleep(0.01)
"""


def test_wait_exit_wakes_on_the_childs_exit(tmp_path):
    flag = tmp_path / "go"
    p = ManagedProcess("w", [sys.executable, "-c", EXIT_ON_FILE, str(flag)], tmp_path / "w.log").start()
    assert wait_until(lambda: "ready" in p.log_tail(), 10.0)
    assert p.wait_exit(0.01) is False and p.running
    flag.touch()
    assert p.wait_exit(10.0) is True and p.poll() == 0
    res = p.stop(timeout_s=1.0)
    assert res.how == "exited" and res.unexpected


def test_fatal_marker_is_found_however_much_output_follows(tmp_path):
    p = ManagedProcess(
        "n", [sys.executable, "-c", NOISY_AFTER_FATAL], tmp_path / "n.log", fatal_markers=("cannot start",)
    ).start()
    try:
        assert wait_until(lambda: "ready" in p.log_tail(), 10.0)
        assert p.reported_fatal() == "cannot start"
        assert p.reported_fatal() == "cannot start"  # it stays reported
    finally:
        p.stop(timeout_s=0.3)


def _second_leaves_when_the_first_is_stopped(tmp_path, wait_for_it: bool) -> tuple[Supervisor, Path]:
    """Two children; stopping the first lets the second end on its own (as the companion does once
    the simulator closes its lockstep), at once (``wait_for_it``: before the supervisor comes to
    it) or in its own time. The first is stopped without a grace."""
    flag = tmp_path / "go"
    sup = Supervisor(stop_timeout_s=5.0)
    first = sup.start(ManagedProcess("first", [sys.executable, "-c", CLEAN], tmp_path / "first.log"))
    second = sup.start(
        ManagedProcess("second", [sys.executable, "-c", EXIT_ON_FILE, str(flag)], tmp_path / "second.log")
    )
    assert wait_until(lambda: "ready" in first.log_tail() and "ready" in second.log_tail(), 10.0)
    stop_first = first.stop

    def stop_and_let_the_second_leave(timeout_s, grace_s=0.0):
        assert grace_s == 0.0
        result = stop_first(timeout_s, grace_s)
        flag.write_text("")
        if wait_for_it:
            assert second.wait_exit(10.0)
        return result

    first.stop = stop_and_let_the_second_leave
    return sup, flag


def test_a_child_that_ends_because_another_was_stopped_first_is_not_unexpected(tmp_path):
    """The companion leaves when the simulator closes its lockstep, i.e. while the supervisor is
    still stopping the simulator: that exit answers the stop, it is not a crash."""
    sup, _ = _second_leaves_when_the_first_is_stopped(tmp_path, wait_for_it=True)
    a, b = sup.stop_all(reverse=False)
    assert a.how == "sigint" and not a.unexpected
    assert b.how == "exited" and b.returncode == 0 and not b.unexpected


def test_a_grace_lets_a_child_end_on_its_own_after_the_first_was_stopped(tmp_path):
    """The lockstep companion's end: it leaves by itself once the simulator is gone (its last tick
    done), so the runner gives it a grace before interrupting it; the first child gets none."""
    sup, _ = _second_leaves_when_the_first_is_stopped(tmp_path, wait_for_it=False)
    a, b = sup.stop_all(reverse=False, grace_s=30.0)  # a bound, not a timing window: it ends at once
    assert a.how == "sigint"
    assert b.how == "exited" and b.returncode == 0 and not b.unexpected


def test_a_child_that_leaves_after_the_runs_end_was_announced_is_not_unexpected(tmp_path):
    """A lockstep run's last tick: the ground station calls ``expect_exits`` before its answer goes
    out, and the simulator may leave at once, before the teardown's ``stop_all`` (a loaded machine
    gave the teardown that much time: the simulator was reported unexpected). A child that had
    already ended before the announcement still is."""
    flag = tmp_path / "go"
    sup = Supervisor(stop_timeout_s=5.0)
    crashed = sup.start(ManagedProcess("crashed", [sys.executable, "-c", CRASH], tmp_path / "c.log"))
    sim = sup.start(
        ManagedProcess("sim", [sys.executable, "-c", EXIT_ON_FILE, str(flag)], tmp_path / "sim.log")
    )
    assert wait_until(lambda: "ready" in sim.log_tail(), 10.0) and crashed.wait_exit(10.0)
    sup.expect_exits()
    flag.write_text("")
    assert sim.wait_exit(10.0)
    sup.check()  # what ended after the announcement is no crash for the supervision either
    a, b = sup.stop_all(reverse=False)
    assert a.how == "exited" and a.returncode == 3 and a.unexpected
    assert b.how == "exited" and b.returncode == 0 and not b.unexpected
    sup.expect_exits()  # again: nothing changes
    assert sup.stop_all(reverse=False) == [a, b]
