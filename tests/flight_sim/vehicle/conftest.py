import os
import threading
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")


class Client:
    """A pymavlink GCS-side client (sysid 245, compid 190) on a loopback udpin port."""

    def __init__(self, port: int) -> None:
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=245, source_component=190, dialect="common"
        )
        self.mav = self.conn.mav

    def recv(self, mtype, timeout_s=3.0, cond=None):
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            m = self.conn.recv_match(type=mtype, blocking=True, timeout=0.1)
            if m is not None and (cond is None or cond(m)):
                return m
        raise AssertionError(f"no {mtype} within {timeout_s} s")

    def drain(self):
        """Drop everything buffered so that the next recv() sees fresh messages."""
        while self.conn.recv_msg() is not None:
            pass

    def ping(self, time_usec: int, tries: int = 10):
        """Send PINGs until one is answered (garbage may swallow the frame after it, as on any
        MAVLink link: a client retries); the reply, or None after ``tries``."""
        for seq in range(tries):
            self.mav.ping_send(time_usec, seq, 0, 0)
            try:
                return self.recv("PING", 0.3, cond=lambda m: m.time_usec == time_usec)
            except AssertionError:
                continue
        return None

    def command(self, cmd, *params, target_component=1, timeout_s=3.0):
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(1, target_component, cmd, 0, *p)
        return self.recv("COMMAND_ACK", timeout_s, cond=lambda m: m.command == cmd)

    def close(self):
        self.conn.close()


def wait_sim_s(srv, dt_s: float, timeout_s: float = 30.0) -> float:
    """Block until the server's simulated time has advanced by ``dt_s``; returns the simulated time (s).

    Durations in the tests are measured on the simulator's own clock, so a loaded machine (a real-time
    run that falls behind the wall clock) changes nothing; the wall timeout only keeps a stalled run
    from hanging.
    """
    t_end_ns = srv.vehicle.state.t_ns + round(dt_s * 1e9)
    deadline = time.monotonic() + timeout_s
    while (t_ns := srv.vehicle.state.t_ns) < t_end_ns:
        if time.monotonic() > deadline:
            raise AssertionError(f"simulated time stalled at {t_ns / 1e9:.3f} s")
        time.sleep(0.002)
    return t_ns / 1e9


@pytest.fixture
def realtime_sim():
    """Start a real-time SimServer (no camera) in a thread on the given port; yields (server, client)."""
    from flight_sim.serve import ServeConfig, SimServer

    made = []

    def start(port: int, autopilot: str = "px4", scenario: str | None = None):
        srv = SimServer(
            ServeConfig(
                scenario=scenario,
                mavlink=(f"udpout:127.0.0.1:{port}",),
                camera=False,
                autopilot=autopilot,
                duration_s=120,
            )
        )
        client = Client(port)
        th = threading.Thread(target=srv.run, daemon=True)
        th.start()
        made.append((srv, client, th))
        client.recv("HEARTBEAT", 5.0)
        return srv, client

    yield start
    for srv, client, th in made:
        srv.stop()
        th.join(timeout=5)
        srv.close()
        client.close()
