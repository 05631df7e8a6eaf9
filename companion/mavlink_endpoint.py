"""MAVLink endpoint URLs shared by the companion and the simulator: serial ports and the rest.

A serial endpoint is ``serial:DEV:BAUD``, ``serial:DEV`` (``DEFAULT_BAUD``), or a bare device path
``/dev/ttyACM0`` / ``/dev/ttyACM0:BAUD``. pymavlink itself takes no ``serial:`` prefix (it would
parse ``serial:/dev/ttyTHS1:921600`` as a UDP address), so :func:`open_mavlink` opens serial
endpoints itself and hands every other URL to ``mavutil.mavlink_connection``.

Errors are one line naming the device: a bad baud is a ``ValueError`` (said when the config
loads: the config's ``__post_init__`` calls :func:`parse_serial`); a missing device, a device the user may not open
or a missing pyserial is a :class:`SerialPortError` (an ``OSError``) when the port is opened.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

__all__ = [
    "DEFAULT_BAUD",
    "STANDARD_BAUDS",
    "SerialEndpoint",
    "SerialPortError",
    "check_endpoint",
    "check_serial_device",
    "open_mavlink",
    "parse_serial",
]

#: the baud of ``serial:DEV`` without one (the telemetry radios' and PX4 TELEM1's default)
DEFAULT_BAUD = 57600
#: the rates Linux termios names (B1200 ... B4000000); a UART at another rate is a typo
STANDARD_BAUDS = (
    1200, 1800, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000,
    921600, 1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000,
)  # fmt: skip


class SerialPortError(OSError):
    """A serial device that cannot be opened (missing, permission denied, pyserial missing)."""


@dataclass(frozen=True)
class SerialEndpoint:
    device: str
    baud: int

    @property
    def mavsdk_url(self) -> str:
        """MAVSDK's form of the same port: ``serial:///dev/ttyTHS1:921600``."""
        return f"serial://{self.device}:{self.baud}"


def _baud(text: str, url: str, where: str) -> int:
    try:
        baud = int(text)
    except ValueError:
        baud = 0
    if baud not in STANDARD_BAUDS:
        raise ValueError(
            f"{where}: serial baud {text!r} in {url!r} is not a standard rate "
            f"(a positive integer Linux names, e.g. 57600, 115200, 921600)",
        )
    return baud


def parse_serial(url: str, where: str = "url") -> SerialEndpoint | None:
    """The serial port ``url`` names, or None when it is not a serial URL (UDP, TCP, a MAVSDK URL).

    The baud is the text after the device's last colon; a device path that itself holds a colon
    (``/dev/serial/by-path/...:1.0``) is taken whole when it exists. ValueError (``where``: the
    config key naming the URL) for a bad baud or an empty device.
    """
    if url.startswith("serial:") and not url.startswith("serial://"):
        rest = url[len("serial:") :]
    elif url.startswith("/dev/"):
        rest = url
    else:
        return None
    if not rest:
        raise ValueError(f"{where}: {url!r} names no serial device (serial:/dev/ttyTHS1:921600)")
    device, sep, baud_text = rest.rpartition(":")
    if not sep or os.path.exists(rest):
        return SerialEndpoint(rest, DEFAULT_BAUD)
    if not device:
        raise ValueError(f"{where}: {url!r} names no serial device (serial:/dev/ttyTHS1:921600)")
    return SerialEndpoint(device, _baud(baud_text, url, where))


def check_serial_device(device: str) -> None:
    """SerialPortError, naming ``device``, when it is missing or this user may not read and write it."""
    if not os.path.exists(device):
        raise SerialPortError(f"serial device {device} does not exist (is the autopilot connected?)")
    if not os.access(device, os.R_OK | os.W_OK):
        raise SerialPortError(
            f"permission denied on serial device {device} (add the user to its group, e.g. dialout)"
        )


def check_endpoint(url: str) -> None:
    """:func:`check_serial_device` for the device a serial URL names (pymavlink's or MAVSDK's
    ``serial://DEV:BAUD`` form); nothing for any other URL. Called before a link is opened, so a
    missing port is said before anything else starts."""
    if url.startswith("serial://"):
        url = "serial:" + url[len("serial://") :]
    ep = parse_serial(url)
    if ep is not None:
        check_serial_device(ep.device)


def _open_serial(ep: SerialEndpoint, source_system: int, source_component: int, autoreconnect: bool):
    check_serial_device(ep.device)
    try:
        import serial
    except ImportError:
        raise SerialPortError(
            f"serial device {ep.device}: pyserial is not installed (pip install pyserial)"
        ) from None
    from pymavlink import mavutil

    try:
        return mavutil.mavserial(
            ep.device,
            baud=ep.baud,
            source_system=source_system,
            source_component=source_component,
            autoreconnect=autoreconnect,
        )
    except (serial.SerialException, OSError) as exc:
        raise SerialPortError(f"serial device {ep.device} at {ep.baud} baud: {exc}") from exc


def open_mavlink(
    url: str,
    *,
    source_system: int,
    source_component: int,
    dialect: str,
    autoreconnect: bool = False,
):
    """The pymavlink connection of ``url`` (a serial endpoint opened here, any other URL by pymavlink)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    ep = parse_serial(url)
    if ep is None:
        return mavutil.mavlink_connection(
            url,
            source_system=source_system,
            source_component=source_component,
            dialect=dialect,
            autoreconnect=autoreconnect,
        )
    mavutil.set_dialect(dialect)
    return _open_serial(ep, source_system, source_component, autoreconnect)
