"""MAVLink 2 signing: the key file, timestamps from the injected clock, a signed companion and a
signed ``flight-sim serve`` over 127.0.0.1, and unsigned or wrongly signed messages refused and counted."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from pymavlink import mavutil

from companion.camera_component import CameraComponent
from companion.camera_requests import TrackingReport, TrackRectRequest
from companion.config import CompanionConfig
from companion.mavlink_signing import LinkSigning, load_signing_key, signing_timestamp_10us
from companion.vehicle import open_link
from pvtpp.clock import VirtualClock
from pvtpp.config import ConfigError, from_dict
from tests.companion.doubles import udp_sim_server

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
    key_file = _key_file(tmp_path, KEY.hex())
    srv = udp_sim_server(PORT, signing_key=str(key_file))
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


def test_gcs_signing_is_its_own_config_section_and_refused_on_the_shared_link(tmp_path):
    key_file = str(_key_file(tmp_path, KEY.hex()))
    cfg = from_dict(CompanionConfig, {"gcs": {"signing": {"key_file": key_file, "link_id": 2}}})
    assert cfg.gcs.signing.enabled and cfg.gcs.signing.require_signed and not cfg.vehicle.signing.enabled
    with pytest.raises(ConfigError, match="gcs.signing: the GCS shares the vehicle link"):
        from_dict(CompanionConfig, {"gcs": {"url": "vehicle", "signing": {"key_file": key_file}}})
    with pytest.raises(ConfigError, match="gcs.signing.link_id must be in"):
        from_dict(CompanionConfig, {"gcs": {"signing": {"link_id": 300}}})


def _is(x, mtype: str) -> bool:
    return hasattr(x, "get_type") and x.get_type() == mtype


def _gcs_pump(camera, gcs, clock, until, what: str, wall_s: float = 10.0) -> list:
    """Step the camera component on ``clock`` and read what reaches ``gcs`` until ``until(received)``."""
    received: list = []
    stall = time.monotonic() + wall_s  # guards a stall only
    while not until(received):
        assert time.monotonic() < stall, f"no {what}"
        clock.advance_s(0.05)
        camera.tick(clock.now_s(), TrackingReport("IDLE"))
        received.extend(camera.poll(clock.now_s(), TrackingReport("IDLE")))
        while (msg := gcs.recv_match(blocking=False)) is not None:
            received.append(msg)
        time.sleep(0.01)
    return received


def test_the_camera_component_signs_its_gcs_link_and_refuses_unsigned_commands():
    """On its own link with ``gcs.signing``: its HEARTBEAT and ACK are signed; a signed TRACK is
    handed to the owner, the same command unsigned or signed with another key is dropped and counted."""
    clock = VirtualClock()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{PORT + 7}", source_system=255, source_component=190)
    gcs.setup_signing(KEY, sign_outgoing=True, initial_timestamp=10**7, link_id=4)
    signing = LinkSigning(KEY, clock, link_id=2, name="GCS link")
    camera = CameraComponent(f"udpout:127.0.0.1:{PORT + 7}", system_id=1, signing=signing)
    try:
        first = _gcs_pump(camera, gcs, clock, lambda r: any(_is(x, "HEARTBEAT") for x in r), "HEARTBEAT")
        beat = next(x for x in first if _is(x, "HEARTBEAT"))
        assert beat.get_signed() and beat.get_link_id() == 2
        track = (m.MAV_CMD_CAMERA_TRACK_RECTANGLE, 0, 0.4, 0.4, 0.6, 0.6, 0, 0, 0)
        wrong = _sender(WRONG_KEY)
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        target = camera.conn.port.getsockname()
        for sender in (_sender(None), wrong):  # unsigned, then signed with another key
            raw.sendto(_packed(sender, sender.command_long_encode(1, 100, *track)), target)
        gcs.mav.command_long_send(1, 100, *track)  # signed with the key
        got = _gcs_pump(
            camera, gcs, clock, lambda r: any(isinstance(x, TrackRectRequest) for x in r), "request"
        )
        requests = [x for x in got if isinstance(x, TrackRectRequest)]
        assert len(requests) == 1 and requests[0].origin.system_id == 255
        assert signing.n_rejected == 2  # the unsigned and the wrongly signed command
        camera.answer(requests[0], clock.now_s(), "accepted")
        acks = _gcs_pump(
            camera,
            gcs,
            clock,
            lambda r: any(getattr(x, "get_type", lambda: "")() == "COMMAND_ACK" for x in r),
            "ACK",
        )
        ack = next(x for x in acks if getattr(x, "get_type", lambda: "")() == "COMMAND_ACK")
        assert ack.get_signed() and ack.result == m.MAV_RESULT_ACCEPTED
        raw.close()
    finally:
        camera.close()
        gcs.close()


def test_the_camera_component_on_a_signed_vehicle_link_signs_with_the_links_state():
    clock = VirtualClock()
    autopilot = mavutil.mavlink_connection(f"udpin:127.0.0.1:{PORT + 8}", source_system=1, source_component=1)
    autopilot.setup_signing(KEY, sign_outgoing=True, initial_timestamp=0, link_id=1)
    signing = LinkSigning(KEY, clock, link_id=1, name="vehicle link")
    link = open_link(f"udpout:127.0.0.1:{PORT + 8}", clock, system_id=1, component_id=191, signing=signing)
    camera = CameraComponent("vehicle", shared_link=link, system_id=1)
    try:
        stall = time.monotonic() + 10.0
        camera_beats = []
        while not camera_beats:
            assert time.monotonic() < stall, "no camera HEARTBEAT at the autopilot"
            clock.advance_s(0.05)
            camera.tick(clock.now_s(), TrackingReport("IDLE"))
            msg = autopilot.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
            if msg is not None and msg.get_srcComponent() == 100:
                camera_beats.append(msg)
        assert camera_beats[0].get_signed()  # before: the camera's own encoder sent it unsigned
        assert autopilot.mav.signing.badsig_count == 0
        with pytest.raises(ValueError, match="the shared link's own signing applies"):
            CameraComponent("vehicle", shared_link=link, signing=signing)
    finally:
        link.close()
        autopilot.close()
