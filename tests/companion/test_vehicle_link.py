"""The pymavlink vehicle link: ArduPilot GUIDED, FOLLOW_TARGET under its own sysid, garbage bytes."""

from __future__ import annotations

import math
import socket

import pytest
from pymavlink import mavutil

from companion.config import CompanionConfig
from companion.vehicle.base import LinkError
from companion.vehicle.mavlink import MavlinkVehicleLink, quat_to_euler_deg
from tests.companion.harness import make_rig

m = mavutil.mavlink


def start(rig):
    rig.step(n=3)
    rig.companion.request_track(rig.camera_src.true_box(rig.clock.now_s()), rig.clock.now_s())


def test_ardupilot_gets_guided_without_waiting_for_a_stream():
    with make_rig(14781, 14782, autopilot="ardupilot") as rig:
        start(rig)
        rig.step(n=50)
        modes = [
            msg for _, msg in rig.autopilot.of_type("COMMAND_LONG") if msg.command == m.MAV_CMD_DO_SET_MODE
        ]
        assert modes and modes[0].param1 == m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and modes[0].param2 == 4
        assert rig.companion.vehicle.state.autopilot == "ardupilot" and rig.companion.vehicle.engaged
        assert len(modes) == 1  # the heartbeat showed GUIDED: no repeats


def test_follow_target_own_sysid_rate_and_amsl_altitude():
    cfg = CompanionConfig()
    cfg.vehicle.follow_target.enabled = True
    with make_rig(14783, 14784, config=cfg, follow_system_id=2) as rig:
        start(rig)
        rig.step(n=200)
        ft = rig.autopilot.of_type("FOLLOW_TARGET")
        # the rate on the companion's clock: the message's own timestamp (ms), not when it arrived
        in_1s = [msg for _, msg in ft if 1.0 <= msg.timestamp / 1000 < 2.0]
        assert len(in_1s) >= 10
        msg = ft[-1][1]
        assert msg.get_srcSystem() == 2 and msg.est_capabilities & 1
        assert msg.alt == pytest.approx(400.0, abs=0.01)  # the ground under a vehicle 20 m above 400 m AMSL
        lat, lon = msg.lat / 1e7, msg.lon / 1e7
        d = math.hypot((lat - 47.0) * 111_320, (lon - 8.0) * 111_320 * math.cos(math.radians(47)))
        assert 1.0 < d < 200.0
        sps = rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED")
        assert all(s.get_srcSystem() == 1 for _, s in sps)


def test_follow_target_must_not_share_the_vehicle_sysid():
    with pytest.raises(LinkError, match="own system id"):
        MavlinkVehicleLink("udpin:127.0.0.1:14785", system_id=1, follow_system_id=1)


def test_garbage_bytes_are_counted_not_fatal():
    with make_rig(14786, 14787) as rig:
        start(rig)
        rig.step(n=20)
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for i in range(5):
            s.sendto(bytes([0xFD, 9, 0, 0, 1, 1, 1, 0, 0, 0]) + bytes(range(i, i + 30)), ("127.0.0.1", 14786))
        s.close()
        n_before = len(rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED"))
        rig.step(n=50)
        assert rig.companion.vehicle.n_bad > 0
        assert len(rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED")) > n_before + 5


def test_gimbal_attitude_status_is_read_in_the_body_frame():
    assert quat_to_euler_deg([1, 0, 0, 0]) == (0.0, 0.0, 0.0)
    half = math.radians(-30) / 2
    _, pitch, _ = quat_to_euler_deg([math.cos(half), 0, math.sin(half), 0])
    assert pitch == pytest.approx(-30.0)


def test_the_url_chooses_the_backend_and_an_explicit_backend_keeps_its_meaning():
    from companion.vehicle import link_backend
    from pvtpp.config import ConfigError, from_dict

    for url in (
        "udpin:0.0.0.0:14540",
        "udpout:127.0.0.1:14550",
        "tcp:127.0.0.1:5760",
        "serial:/dev/ttyTHS1:921600",
        "/dev/ttyUSB0",
    ):
        assert link_backend(url) == "pymavlink", url
    for url in (
        "udpin://0.0.0.0:14540",
        "udpout://10.0.0.2:14550",
        "udp://:14540",
        "tcpout://10.0.0.2:5760",
        "serial:///dev/ttyTHS1:921600",
    ):
        assert link_backend(url) == "mavsdk", url
    assert link_backend("udpin:0.0.0.0:14540", "mavsdk") == "mavsdk"  # translated by the MAVSDK link
    assert link_backend("udpin:0.0.0.0:14540", "pymavlink") == "pymavlink"
    with pytest.raises(ValueError, match="is a MAVSDK URL, but vehicle.backend is pymavlink"):
        link_backend("udpin://0.0.0.0:14540", "pymavlink")
    # the default config and a mission's (no backend key) stay on pymavlink; old configs load as before
    assert CompanionConfig().vehicle.link_backend() == "pymavlink"
    assert (
        from_dict(CompanionConfig, {"vehicle": {"url": "udpin:127.0.0.1:14540"}}).vehicle.link_backend()
        == "pymavlink"
    )
    old = from_dict(CompanionConfig, {"vehicle": {"url": "udpin:0.0.0.0:14540", "backend": "mavsdk"}})
    assert old.vehicle.link_backend() == "mavsdk"
    assert (
        from_dict(CompanionConfig, {"vehicle": {"url": "udpin://0.0.0.0:14540"}}).vehicle.link_backend()
        == "mavsdk"
    )
    with pytest.raises(
        ConfigError, match="key 'vehicle': vehicle URL 'udpin://0.0.0.0:14540' is a MAVSDK URL"
    ):
        from_dict(CompanionConfig, {"vehicle": {"url": "udpin://0.0.0.0:14540", "backend": "pymavlink"}})
    with pytest.raises(ConfigError, match="mavsdk vehicle backend .*wall-clock threads"):
        from_dict(
            CompanionConfig, {"lockstep": {"enabled": True}, "vehicle": {"url": "udpin://0.0.0.0:14540"}}
        )
