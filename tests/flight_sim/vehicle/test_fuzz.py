"""Standing fuzz test of the simulated vehicle (issue 15): seeded random bytes and well-framed
messages of every dialect id with random field values over real loopback MAVLink. The server keeps
running, stays sane (finite state, still answering), and counts what it could not parse."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from tests.flight_sim.vehicle.conftest import wait_sim_s
from tests.mavfuzz import random_bytes, random_frames

PORT = 14614
SEED = 16


def test_random_bytes_and_messages_of_every_id_are_survived(realtime_sim):
    srv, c = realtime_sim(PORT)
    for k in range(16):
        c.conn.write(random_bytes(SEED + k, 2048))
    n = 0
    for _, frame in random_frames(SEED, per_id=2):
        c.conn.write(frame)
        n += 1
    assert n > 600
    wait_sim_s(srv, 0.5)  # the server ran on through all of it
    assert srv.links[0].bad_data > 0, "the random bytes were not counted as bad data"
    s = srv.vehicle.state
    assert all(math.isfinite(v) for v in (s.north_m, s.east_m, s.down_m, s.yaw_rad))
    c.drain()
    # still answering: a PING and a command
    assert c.ping(777) is not None, "no PING reply after the fuzz"
    ack = c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    c.recv("HEARTBEAT", 2.0)
