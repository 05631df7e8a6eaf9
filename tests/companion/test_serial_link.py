"""The serial autopilot link: ``serial:DEV:BAUD`` URLs, one-line errors, and a flight over a pty.

The pty flight: two pseudo-terminal pairs joined by a relay thread (the "cable"), ``flight-sim
serve``'s SimServer on one named end and the companion's pymavlink link on the other, both at
921600 baud. The relay parses what crosses it in each direction, so the test sees the wire.
"""

from __future__ import annotations

import contextlib
import os
import pty
import select
import termios
import threading
import time
import tty

import pytest
from pymavlink import mavutil

from companion.config import CompanionConfig
from companion.control import VelocitySetpoint
from companion.mavlink_endpoint import DEFAULT_BAUD, SerialEndpoint, check_endpoint, parse_serial
from companion.mavlink_ids import COMPONENT_CAMERA
from companion.vehicle import LinkError, open_link
from companion.vehicle.mavsdk_link import mavsdk_url
from pvtpp.clock import MonotonicClock, VirtualClock
from pvtpp.config import ConfigError, from_dict

m = mavutil.mavlink


def test_serial_urls_parse_with_the_baud_or_the_default():
    assert parse_serial("serial:/dev/ttyTHS1:921600") == SerialEndpoint("/dev/ttyTHS1", 921600)
    assert parse_serial("serial:/dev/ttyACM0") == SerialEndpoint("/dev/ttyACM0", DEFAULT_BAUD)
    assert parse_serial("/dev/ttyACM0") == SerialEndpoint("/dev/ttyACM0", 57600)
    assert parse_serial("/dev/ttyUSB0:115200") == SerialEndpoint("/dev/ttyUSB0", 115200)
    for other in ("udpin:0.0.0.0:14540", "tcp:127.0.0.1:5760", "serial:///dev/ttyS0:57600"):
        assert parse_serial(other) is None
    # MAVSDK gets its own form, the baud spelled out
    assert mavsdk_url("serial:/dev/ttyTHS1:921600") == "serial:///dev/ttyTHS1:921600"
    assert mavsdk_url("/dev/ttyACM0") == "serial:///dev/ttyACM0:57600"


@pytest.mark.parametrize("baud", ["fast", "-921600", "0", "921601", "9216", ""])
def test_a_bad_baud_is_a_config_error_at_load(baud):
    url = f"serial:/dev/ttyTHS1:{baud}"
    with pytest.raises(ConfigError, match=r"vehicle\.url: serial baud .* is not a standard rate") as exc:
        from_dict(CompanionConfig, {"vehicle": {"url": url}})
    assert "\n" not in str(exc.value)
    with pytest.raises(ValueError, match=r"mavlink: serial baud"):
        from flight_sim.serve_config import ServeConfig

        ServeConfig(mavlink=(url,))


def test_a_missing_device_is_one_line_naming_it(tmp_path):
    dev = tmp_path / "ttyTHS1"
    for backend in ("pymavlink", "mavsdk"):
        with pytest.raises(LinkError, match=f"serial device {dev} does not exist") as exc:
            open_link(
                f"serial:{dev}:921600", MonotonicClock(), backend=backend, system_id=1, component_id=191
            )
        assert "\n" not in str(exc.value)
    with pytest.raises(OSError, match=f"serial device {dev} does not exist"):
        check_endpoint(f"serial://{dev}:921600")  # what build_companion says before opening anything


def test_a_device_without_permission_is_one_line_naming_it(tmp_path, monkeypatch):
    import companion.mavlink_endpoint as ep

    dev = tmp_path / "ttyTHS1"
    dev.touch()
    real_access = os.access
    monkeypatch.setattr(
        ep.os, "access", lambda p, mode: False if str(p) == str(dev) else real_access(p, mode)
    )
    with pytest.raises(LinkError, match=f"permission denied on serial device {dev}"):
        open_link(f"serial:{dev}:921600", MonotonicClock(), system_id=1, component_id=191)


class Cable:
    """Two pty pairs joined master to master: ``sim_dev`` and ``companion_dev`` are the two ends."""

    def __init__(self) -> None:
        self._a_master, a_slave = pty.openpty()
        self._b_master, b_slave = pty.openpty()
        self._slaves = (a_slave, b_slave)
        for fd in (self._a_master, self._b_master, a_slave, b_slave):
            tty.setraw(fd)
        self.sim_dev, self.companion_dev = os.ttyname(a_slave), os.ttyname(b_slave)
        self._parse = {
            "to_companion": m.MAVLink(None, srcSystem=0, srcComponent=0),
            "to_sim": m.MAVLink(None, srcSystem=0, srcComponent=0),
        }
        for p in self._parse.values():
            p.robust_parsing = True
        self.seen: dict[str, list] = {"to_companion": [], "to_sim": []}
        self.inject: list[bytes] = []  # packed messages to write towards the companion
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._relay, daemon=True)
        self._thread.start()

    def _relay(self) -> None:
        ways = {self._a_master: (self._b_master, "to_companion"), self._b_master: (self._a_master, "to_sim")}
        while not self._stop.is_set():
            ready, _, _ = select.select(list(ways), [], [], 0.02)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:  # the other end not open (yet / any more)
                    continue
                out, way = ways[fd]
                msgs = [
                    msg for msg in self._parse[way].parse_buffer(data) or [] if msg.get_type() != "BAD_DATA"
                ]
                self.seen[way].extend(msgs)
                # whole messages only, so an injected one never lands inside another
                os.write(out, b"".join(bytes(msg.get_msgbuf()) for msg in msgs))
            while self.inject:  # the autopilot's routing: a GCS's message onto the companion's cable
                os.write(self._b_master, self.inject.pop(0))

    def types(self, way: str) -> set[str]:
        return {msg.get_type() for msg in list(self.seen[way])}

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (self._a_master, self._b_master, *self._slaves):
            os.close(fd)


def test_a_flight_over_a_serial_cable_at_921600():
    """SimServer and a companion (its camera component on the vehicle link) on the two ends of a
    serial cable: heartbeats both ways, a GCS's TRACK routed through the autopilot is ACKed,
    setpoints reach the simulated autopilot and the OFFBOARD mode command is ACKed and reached."""
    from companion.app import Companion
    from companion.camera_component import CameraComponent
    from companion.pipeline import FixedLatency, TrackingPipeline
    from flight_sim.serve import ServeConfig, SimServer
    from tests.companion.doubles import BlobTracker, ConstantVelocityPredictor, SyntheticCamera

    cable = Cable()
    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v0",  # starts airborne
            mavlink=(f"serial:{cable.sim_dev}:921600",),
            camera=False,
            zenoh_listen=("tcp/127.0.0.1:47291",),
            duration_s=60,
        )
    )
    clock = VirtualClock()  # advanced with the wall clock below (the synthetic camera's frame times)
    config = CompanionConfig()
    link = open_link(f"serial:{cable.companion_dev}:921600", clock, system_id=1, component_id=191)
    src = SyntheticCamera(clock)
    pipeline = TrackingPipeline(
        BlobTracker(), ConstantVelocityPredictor(), clock, latency=FixedLatency(0.045)
    )
    camera = CameraComponent("vehicle", shared_link=link, system_id=1, width_px=320, height_px=240)
    companion = Companion(config, clock, src, pipeline, link, camera, None)
    gcs = m.MAVLink(None, srcSystem=255, srcComponent=190)
    sim = threading.Thread(target=srv.run, daemon=True)
    sim.start()

    def track_acks() -> list[int]:
        return [
            a.result
            for a in list(cable.seen["to_sim"])
            if a.get_type() == "COMMAND_ACK"
            and a.command == m.MAV_CMD_CAMERA_TRACK_RECTANGLE
            and a.get_srcComponent() == COMPONENT_CAMERA
        ]

    try:
        assert link.conn.port.baudrate == 921600
        assert termios.tcgetattr(srv.links[0].conn.port.fileno())[4] == termios.B921600
        stall = time.monotonic() + 30.0  # guards a stall only: the flight ends on what it sees
        t_wall = time.monotonic()
        asked = False
        while not (link.engaged and m.MAV_CMD_DO_SET_MODE in link.acks):
            assert time.monotonic() < stall, (
                f"no engagement over the cable: {link.acks}, {cable.types('to_sim')}"
            )
            time.sleep(0.02)
            now = time.monotonic()
            clock.advance_s(now - t_wall)
            t_wall = now
            companion.step()
            if link.autopilot_system_id is not None and not asked and clock.now_s() > 0.5:
                b = src.true_box(clock.now_s()).to_corners()
                cmd = gcs.command_long_encode(
                    1, COMPONENT_CAMERA, m.MAV_CMD_CAMERA_TRACK_RECTANGLE, 0,
                    b[0] / 320, b[1] / 240, b[2] / 320, b[3] / 240, 0, 0, 0,
                )  # fmt: skip
                cable.inject.append(bytes(cmd.pack(gcs)))
                asked = True
        assert link.autopilot_system_id == 1  # learned from the simulator's heartbeat over the cable
        assert track_acks() == [m.MAV_RESULT_ACCEPTED]
        assert companion.supervisor.state.value == "ACTIVE"
        assert link.acks[m.MAV_CMD_DO_SET_MODE] == m.MAV_RESULT_ACCEPTED
        assert {"HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG"} <= cable.types("to_sim")
        assert {"HEARTBEAT", "COMMAND_ACK", "ATTITUDE"} <= cable.types("to_companion")
        assert any(
            h.get_srcComponent() == COMPONENT_CAMERA
            for h in cable.seen["to_sim"]
            if h.get_type() == "HEARTBEAT"
        )
        assert srv.mav.ap.setpoints_received >= link.stream_before_mode
        assert srv.links[0].bad_data == 0 and link.n_bad == 0
    finally:
        srv.stop()
        sim.join(timeout=10)
        srv.close()
        companion.close()
        cable.close()


def test_the_mavsdk_backend_flies_over_the_same_cable():
    """``vehicle.backend: mavsdk`` with ``serial:DEV:BAUD``: MAVSDK opens ``serial://DEV:BAUD``,
    finds the simulated autopilot over the cable, reads its telemetry and streams setpoints."""
    import math

    from flight_sim.serve import ServeConfig, SimServer

    cable = Cable()
    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v0",
            mavlink=(f"serial:{cable.sim_dev}:921600",),
            camera=False,
            zenoh_listen=("tcp/127.0.0.1:47293",),
            duration_s=60,
        )
    )
    clock = MonotonicClock()
    link = open_link(
        f"serial:{cable.companion_dev}:921600", clock, backend="mavsdk", system_id=1, component_id=191
    )
    sim = threading.Thread(target=srv.run, daemon=True)
    sim.start()
    try:
        assert link.url == f"serial://{cable.companion_dev}:921600"
        stall = time.monotonic() + 30.0  # guards a stall only
        while srv.mav.ap.setpoints_received < 20 or not math.isfinite(link.state.north_m):
            assert time.monotonic() < stall, f"MAVSDK over the cable: {cable.types('to_sim')}"
            now = clock.now_s()
            link.poll(now)
            with contextlib.suppress(LinkError):  # no autopilot discovered yet
                link.send_velocity(VelocitySetpoint(1.0, 0.0, 0.0, 0.0), now)
            time.sleep(0.02)
        assert {"HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED"} <= cable.types("to_sim")
        assert srv.links[0].bad_data == 0
    finally:
        srv.stop()
        sim.join(timeout=10)
        srv.close()
        link.close()
        cable.close()
