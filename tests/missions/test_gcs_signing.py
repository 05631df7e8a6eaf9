"""Signing on the missions' side (``mission run --signing-key``): the runner's GCS links, the
simulator's and the companion's command lines, against a signed flight-sim over 127.0.0.1."""

from __future__ import annotations

import os
import socket
import threading
import time

import yaml

from companion.config import CompanionConfig
from missions.gcs import GcsLink
from missions.launch import RunnerOptions, RunnerPorts, companion_argv, sim_argv
from missions.spec import load_spec, validate_spec
from pvtpp.clock import MonotonicClock
from pvtpp.config import from_dict
from tests.companion.doubles import udp_sim_server

PORT = 47660
KEY_HEX = "5a" * 32
LIBRARY = os.path.join(
    os.path.dirname(__file__), "..", "..", "missions", "library", "follow-car-waypoints.yaml"
)


def _key(tmp_path) -> str:
    path = tmp_path / "signing.key"
    path.write_text(KEY_HEX + "\n")
    return str(path)


def test_the_key_reaches_the_simulator_and_the_companion(tmp_path):
    from flight_sim.cli import build_parser

    key = _key(tmp_path)
    spec = validate_spec(load_spec(LIBRARY), "follow-car-waypoints")
    opts = RunnerOptions(signing_key=key)
    args = build_parser().parse_args(sim_argv(spec, RunnerPorts(), tmp_path, opts)[3:])
    assert args.signing_key == key
    companion_argv(spec, RunnerPorts(), tmp_path, opts)
    cfg = from_dict(CompanionConfig, yaml.safe_load((tmp_path / "companion.yaml").read_text()))
    assert (cfg.vehicle.signing.key_file, cfg.vehicle.signing.link_id) == (key, 1)
    assert (cfg.gcs.signing.key_file, cfg.gcs.signing.link_id) == (key, 2)
    unsigned = tmp_path / "plain"
    unsigned.mkdir()
    assert "--signing-key" not in sim_argv(spec, RunnerPorts(), unsigned, RunnerOptions())
    companion_argv(spec, RunnerPorts(), unsigned, RunnerOptions())
    assert "signing" not in yaml.safe_load((unsigned / "companion.yaml").read_text())["vehicle"]


def test_a_signed_gcs_commands_a_signed_simulator_and_drops_unsigned_messages(tmp_path):
    from pymavlink import mavutil

    m = mavutil.mavlink
    key = _key(tmp_path)
    srv = udp_sim_server(PORT, signing_key=key)
    gcs = GcsLink(f"udpin:127.0.0.1:{PORT}", f"udpin:127.0.0.1:{PORT + 2}", MonotonicClock(), key)
    sim = threading.Thread(target=srv.run, daemon=True)
    sim.start()
    injector = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def pump(until, what: str) -> None:
        stall = time.monotonic() + 15.0  # guards a stall only
        while not until():
            assert time.monotonic() < stall, f"no {what} (rejected {gcs.n_rejected_unsigned})"
            gcs.poll()
            time.sleep(0.02)

    try:
        pump(gcs.have_autopilot, "signed autopilot heartbeat")
        since = gcs.arm()
        pump(
            lambda: gcs.ack_for(m.MAV_CMD_COMPONENT_ARM_DISARM, 1, since) is not None, "ACK of the signed ARM"
        )
        assert gcs.ack_for(m.MAV_CMD_COMPONENT_ARM_DISARM, 1, since).accepted
        assert srv.links[0].signing.n_rejected == 0 and gcs.n_rejected_unsigned == 0
        # an unsigned autopilot heartbeat on the GCS port is dropped and counted
        plain = m.MAVLink(None, srcSystem=1, srcComponent=1)
        hb = plain.heartbeat_encode(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 0, 0, m.MAV_STATE_ACTIVE)
        injector.sendto(hb.pack(plain), ("127.0.0.1", PORT))
        pump(lambda: gcs.n_rejected_unsigned >= 1, "refusal of the unsigned heartbeat")
    finally:
        injector.close()
        srv.stop()
        sim.join(timeout=10)
        srv.close()
        gcs.close()
