"""MAVLink 2 signing: the key file, timestamps from the injected clock, a signed companion and a
signed ``flight-sim serve`` over 127.0.0.1, and unsigned or wrongly signed messages refused and counted."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from pymavlink import mavutil

from companion.config import CompanionConfig
from companion.mavlink_signing import LinkSigning, load_signing_key, signing_timestamp_10us
from companion.vehicle import open_link
from pvtpp.clock import VirtualClock
from pvtpp.config import ConfigError, from_dict

m = mavutil.mavlink
KEY = bytes(range(32))
WRONG_KEY = bytes(range(1, 33))
PORT = 47377


def _key_file(tmp_path, text: str, name: str = "signing.key"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, why",
    [
        ("00" * 31, "got 62 characters"),
        ("zz" * 32, "with non-hex ones"),
        ("00" * 33, "got 66 characters"),
        ("", "got 0 characters"),
    ],
)
def test_a_malformed_key_file_is_one_line_naming_it(tmp_path, text, why):
    path = _key_file(tmp_path, text)
    with pytest.raises(
        ValueError, match=f"signing key file {path}: expected 64 hex characters.*{why}"
    ) as exc:
        load_signing_key(path)
    assert "\n" not in str(exc.value)
    with pytest.raises(ConfigError, match=f"signing key file {path}") as exc:
        from_dict(CompanionConfig, {"vehicle": {"signing": {"key_file": str(path)}}})
    assert "\n" not in str(exc.value)
    from flight_sim.serve_config import ServeConfig

    with pytest.raises(ValueError, match=f"signing key file {path}"):
        ServeConfig(signing_key=str(path))


def test_a_missing_key_file_names_it_and_a_good_one_loads(tmp_path):
    with pytest.raises(ValueError, match=f"signing key file {tmp_path / 'nope.key'}: cannot read it"):
        load_signing_key(tmp_path / "nope.key")
    assert load_signing_key(_key_file(tmp_path, KEY.hex().upper() + "\n")) == KEY
    cfg = from_dict(CompanionConfig, {"vehicle": {"signing": {"key_file": str(tmp_path / "signing.key")}}})
    assert cfg.vehicle.signing.enabled and cfg.vehicle.signing.require_signed  # required by default
    assert not CompanionConfig().vehicle.signing.enabled  # unsigned unless a key is configured


def test_signing_timestamps_come_from_the_injected_clock():
    clock = VirtualClock(start_ns=5_000_000_000)
    assert signing_timestamp_10us(clock) == 500_000  # 10 us units
    signing = LinkSigning(KEY, clock, link_id=3)
    link = open_link(f"udpin:127.0.0.1:{PORT + 5}", clock, system_id=1, component_id=191, signing=signing)
    try:
        state = link.conn.mav.signing
        assert (state.timestamp, state.link_id, state.sign_outgoing) == (500_000, 3, True)
        clock.advance_s(2.0)
        link.heartbeat(clock.now_s())  # ticks to the clock, then one per message sent
        assert state.timestamp == 700_001
        clock.set_s(1.0 + clock.now_s())
        state.timestamp = 10**9  # a peer's newer timestamp was heard: never go back to the clock's
        link.heartbeat(clock.now_s())
        assert state.timestamp == 10**9 + 1
    finally:
        link.close()


def _packed(mav, msg) -> bytes:
    return bytes(msg.pack(mav))


def _sender(key: bytes | None, system_id: int = 255):
    mav = m.MAVLink(None, srcSystem=system_id, srcComponent=190)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 10**7
    return mav


def test_a_signed_companion_and_a_signed_sim_talk_and_refuse_the_rest(tmp_path):
    """HEARTBEATs both ways and a command ACKed, all signed; a command unsigned or signed with the
    wrong key is refused by the simulator and counted, and so are such messages at the companion."""
    from flight_sim.serve import ServeConfig, SimServer

    key_file = _key_file(tmp_path, KEY.hex())
    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v0",
            mavlink=(f"udpout:127.0.0.1:{PORT}",),
            camera=False,
            zenoh_listen=(f"tcp/127.0.0.1:{PORT + 1}",),
            duration_s=60,
            signing_key=str(key_file),
        )
    )
    clock = VirtualClock()
    signing = LinkSigning(load_signing_key(key_file), clock, link_id=1, name="vehicle link")
    link = open_link(f"udpin:127.0.0.1:{PORT}", clock, system_id=1, component_id=191, signing=signing)
    seen_signed: list[bool] = []
    link.conn.mav.set_callback(lambda msg: seen_signed.append(msg.get_signed()))
    sim = threading.Thread(target=srv.run, daemon=True)
    sim.start()
    injector = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def pump(until, what: str, wall_s: float = 10.0) -> None:
        stall = time.monotonic() + wall_s  # guards a stall only
        while not until():
            assert time.monotonic() < stall, f"no {what}: acks {link.acks}, bad {link.n_bad}"
            clock.advance_s(0.02)
            link.heartbeat(clock.now_s())
            link.poll(clock.now_s())
            time.sleep(0.02)

    try:
        pump(lambda: link.autopilot_system_id == 1, "signed autopilot HEARTBEAT")
        link.take_gimbal_control(clock.now_s())
        pump(lambda: m.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE in link.acks, "ACK of a signed command")
        assert link.acks[m.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE] == m.MAV_RESULT_ACCEPTED
        assert seen_signed and all(seen_signed)  # everything the companion accepted was signed
        sim_link = srv.links[0]
        assert sim_link.signing.n_rejected == 0 and sim_link.received > 0
        assert signing.n_rejected == 0

        # a GCS without the key (or with another one) asks the simulator for a mode change
        sim_addr = sim_link.conn.port.getsockname()
        for key in (None, WRONG_KEY):
            mav = _sender(key)
            cmd = mav.command_long_encode(1, 1, m.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
            injector.sendto(_packed(mav, cmd), ("127.0.0.1", sim_addr[1]))
        pump(lambda: sim_link.signing.n_rejected == 2, "refusal of the unsigned commands")
        t_end = clock.now_s() + 0.5
        pump(lambda: clock.now_s() >= t_end, "time")
        assert m.MAV_CMD_DO_SET_MODE not in link.acks  # never executed, never answered

        # and the companion drops the same from anyone
        n_bad = link.n_bad
        for key in (None, WRONG_KEY):
            mav = _sender(key, system_id=1)
            hb = mav.heartbeat_encode(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 0, 0, m.MAV_STATE_ACTIVE)
            injector.sendto(_packed(mav, hb), ("127.0.0.1", PORT))
        pump(lambda: signing.n_rejected == 2, "refusal at the companion")
        assert link.n_bad == n_bad + 2
    finally:
        injector.close()
        srv.stop()
        sim.join(timeout=10)
        srv.close()
        link.close()


def test_the_config_key_signs_the_vehicle_link_and_mavsdk_refuses_it(tmp_path):
    from companion.factory import open_vehicle

    key_file = _key_file(tmp_path, KEY.hex())
    cfg = from_dict(
        CompanionConfig,
        {
            "vehicle": {
                "url": f"udpin:127.0.0.1:{PORT + 6}",
                "signing": {"key_file": str(key_file), "link_id": 7},
            }
        },
    )
    link = open_vehicle(cfg.vehicle, VirtualClock())
    try:
        state = link.conn.mav.signing
        assert (state.secret_key, state.link_id, state.sign_outgoing) == (KEY, 7, True)
        assert link.signing.require_signed
    finally:
        link.close()
    with pytest.raises(ConfigError, match="signing is supported on the pymavlink backend only"):
        from_dict(
            CompanionConfig,
            {"vehicle": {"url": "udpin://0.0.0.0:14540", "signing": {"key_file": str(key_file)}}},
        )
