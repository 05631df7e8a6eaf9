"""TIMESYNC with the autopilot (``companion.vehicle.timesync``): the offset from round trips, the
telemetry stamps it gives, and the exchange over 127.0.0.1 against flight-sim's MAVLink server."""

from __future__ import annotations

import threading
import time

import pytest

from companion.attitude import TelemetryAttitude
from companion.config import VehicleLinkConfig
from companion.factory import open_vehicle
from companion.sources.stamps import CaptureSync
from companion.vehicle import open_link
from companion.vehicle.timesync import NS_PER_S, Timesync
from pvtpp.clock import MonotonicClock, VirtualClock
from tests.companion.doubles import udp_sim_server

PORT = 47610
#: the autopilot booted this long before our clock's zero (its clock = ours + BOOT_S)
BOOT_S = 123.456789


def _exchange(ts: Timesync, t_s: float, up_s: float, down_s: float) -> None:
    """One request at ``t_s`` answered over a link ``up_s`` out and ``down_s`` back."""
    tc1, ts1 = ts.request(t_s)
    assert tc1 == 0 and ts1 == round(t_s * NS_PER_S)
    t_remote = t_s + up_s + BOOT_S
    ts.on_message(round(t_remote * NS_PER_S), ts1, t_s + up_s + down_s)


def test_the_offset_is_the_shortest_round_trips_midpoint():
    ts = Timesync(interval_s=1.0, window=4)
    assert ts.offset_s is None and ts.to_local(5.0) is None and ts.due(0.0)
    # a 921600-baud link: ~0.4 ms each way, queued now and then
    for i, (up, down) in enumerate([(0.004, 0.0004), (0.0004, 0.0004), (0.0004, 0.009)]):
        _exchange(ts, 10.0 + i, up, down)
    assert ts.offset_s == pytest.approx(BOOT_S, abs=1e-9)  # the symmetric one
    assert ts.uncertainty_s == pytest.approx(0.0004, abs=1e-9)
    assert ts.to_local(BOOT_S + 1.0) == pytest.approx(1.0, abs=1e-9)
    assert not ts.due(12.5) and ts.due(13.0)
    # the smallest arrival - sent offset leaves the one-way delay in (what TIMESYNC removes)
    sync = CaptureSync()
    for t_sent in (20.0, 20.02, 20.04):  # our clock
        mapped = sync.stamp(t_sent + 0.0004, t_sent + BOOT_S)
    assert mapped - 20.04 == pytest.approx(0.0004, abs=1e-9)


def test_foreign_slow_and_request_messages_are_dropped_and_a_reboot_restarts():
    ts = Timesync(window=3, max_rtt_s=0.1)
    # the autopilot's own request: answered with our time (ns), its ts1 mirrored, as it answers ours
    assert ts.on_message(0, 5, 1.0) == (NS_PER_S, 5)
    ts.on_message(7 * NS_PER_S, 99, 1.0)  # a reply to somebody else's request
    _exchange(ts, 2.0, 0.2, 0.2)  # too slow
    assert (ts.n_requests_seen, ts.n_dropped, ts.offset_s) == (1, 2, None)
    _exchange(ts, 3.0, 0.001, 0.001)
    assert ts.offset_s == pytest.approx(BOOT_S, abs=1e-9)
    # the autopilot reboots: its clock restarts near zero, the old offset is dropped at once
    _, ts1 = ts.request(4.0)
    ts.on_message(round(0.5 * NS_PER_S), ts1, 4.002)
    assert ts.offset_s == pytest.approx(0.5 - 4.001, abs=1e-9) and ts.n_replies == 2
    with pytest.raises(ValueError, match="interval_s"):
        Timesync(interval_s=0)


def test_telemetry_stamps_use_the_timesync_offset_once_there_is_one():
    att = TelemetryAttitude("synced")
    att.timesync = Timesync()
    # before a reply: the smallest arrival - sent offset (one-way delay left in)
    att.add_vehicle(10.0 + BOOT_S, 10.0005, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert att.vehicle.newest_t_s == pytest.approx(10.0005, abs=1e-9)
    _exchange(att.timesync, 10.1, 0.0005, 0.0005)
    att.add_vehicle(10.2 + BOOT_S, 10.2005, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert att.vehicle.newest_t_s == pytest.approx(10.2, abs=1e-9)  # when it was sent
    # the gimbal device keeps its own clock: not mapped with the autopilot's offset
    att.add_gimbal(3.0, 10.3005, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), False)
    assert att.gimbal.newest_t_s == pytest.approx(10.3005, abs=1e-9)
    # a stamp is never later than its arrival
    att.add_vehicle(10.5 + BOOT_S, 10.4, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert att.vehicle.newest_t_s == 10.4


def test_timesync_is_configured_on_the_link_and_off_in_lockstep():
    with pytest.raises(ValueError, match="timesync_interval_s"):
        VehicleLinkConfig(timesync_interval_s=-1)
    vc = VehicleLinkConfig(url=f"udpin:127.0.0.1:{PORT + 2}", timesync_interval_s=0.5)
    link = open_vehicle(vc, VirtualClock())
    try:
        assert link.timesync is not None and link.timesync.interval_s == 0.5
    finally:
        link.close()
    link = open_vehicle(vc, VirtualClock(), timesync=False)
    try:
        assert link.timesync is None
    finally:
        link.close()


def test_the_companion_syncs_with_flight_sim_over_loopback():
    srv = udp_sim_server(PORT)
    clock = MonotonicClock()
    link = open_link(f"udpin:127.0.0.1:{PORT}", clock, system_id=1, component_id=191, timesync_interval_s=0.1)
    link.attitude = TelemetryAttitude("synced")
    link.attitude.timesync = link.timesync
    arrivals: list[tuple[float, float]] = []  # (ATTITUDE's time_boot_ms as s, arrival: the poll's time)
    now = [0.0]

    def seen(msg) -> None:
        if msg.get_type() == "ATTITUDE":
            arrivals.append((msg.time_boot_ms / 1000.0, now[0]))

    link.conn.mav.set_callback(seen)
    sim = threading.Thread(target=srv.run, daemon=True)
    sim.start()
    try:
        stall = time.monotonic() + 20.0  # guards a stall only
        while link.timesync.n_replies < 5 or len(arrivals) < 20:
            assert time.monotonic() < stall, f"timesync {vars(link.timesync)}"
            now[0] = clock.now_s()
            link.heartbeat(now[0])
            link.poll(now[0])
            time.sleep(0.01)
        ts = link.timesync
        assert ts.n_dropped == 0 and ts.uncertainty_s is not None
        step_s = 1.0 / srv.config.control_hz  # the simulator answers at its step's time
        for t_boot, t_arrival in arrivals[-10:]:
            # sent before it arrived, within what the exchange leaves open
            assert ts.to_local(t_boot) <= t_arrival + ts.uncertainty_s + step_s
        assert link.attitude.vehicle.newest_t_s == pytest.approx(
            min(ts.to_local(arrivals[-1][0]), arrivals[-1][1]), abs=1e-6
        )
    finally:
        srv.stop()
        sim.join(timeout=10)
        srv.close()
        link.close()


def test_the_autopilots_own_request_is_answered_over_the_link():
    from pymavlink import mavutil

    clock = VirtualClock()
    link = open_link(
        f"udpin:127.0.0.1:{PORT + 5}", clock, system_id=1, component_id=191, timesync_interval_s=1.0
    )
    ap = mavutil.mavlink_connection(f"udpout:127.0.0.1:{PORT + 5}", source_system=1, source_component=1)
    try:
        clock.set_ns(2_500_000_000)
        replies = []
        stall = time.monotonic() + 10.0  # guards a stall only
        while not replies:
            assert time.monotonic() < stall, "no TIMESYNC answer"
            ap.mav.heartbeat_send(2, 12, 0, 0, 4)  # a PX4 quadrotor: the link takes it as its autopilot
            ap.mav.timesync_send(0, 777)  # PX4 syncing the onboard computer's clock on its own
            link.poll(clock.now_s())
            m = ap.recv_match(type="TIMESYNC", blocking=True, timeout=0.05)
            if m is not None and m.ts1 == 777:
                replies.append(m)
        assert replies[0].tc1 == 2_500_000_000 and link.timesync.n_requests_seen >= 1
    finally:
        ap.close()
        link.close()
