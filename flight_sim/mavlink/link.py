"""One MAVLink endpoint of the simulated vehicle.

Any pymavlink URL (``udpout:127.0.0.1:14540``, ``udpin:0.0.0.0:14550``, ``tcpin:...``) or a serial
port (``serial:/dev/ttyS0:921600``, see :mod:`companion.mavlink_endpoint`); it counts
what it sends (the lockstep protocol needs the count on the companion link), survives garbage bytes
(robust parsing: bad bytes are counted, never raised) and can write a ``.tlog`` stamped with
simulated time. With a :class:`~companion.mavlink_signing.LinkSigning` it signs everything it
sends and drops (and counts, in ``signing.n_rejected`` and ``bad_data``) what is not correctly signed.
"""

from __future__ import annotations

import logging
import os
import select
import struct
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from companion.mavlink_endpoint import open_mavlink
from companion.mavlink_ids import COMPONENT_AUTOPILOT
from companion.mavlink_signing import LinkSigning
from flight_sim.mavlink.ids import SYSTEM_ID

__all__ = ["MavlinkLink", "ReceivedMessage"]

log = logging.getLogger(__name__)


@dataclass
class ReceivedMessage:
    msg: object
    link_index: int


class MavlinkLink:
    """One MAVLink endpoint of the simulated vehicle."""

    def __init__(
        self,
        url: str,
        index: int = 0,
        tlog_path: str | Path | None = None,
        signing: LinkSigning | None = None,
    ) -> None:
        self.url = url
        self.index = index
        try:
            self.conn = open_mavlink(
                url,
                source_system=SYSTEM_ID,
                source_component=COMPONENT_AUTOPILOT,
                dialect="common",
                autoreconnect=True,
            )
        except Exception as exc:  # pymavlink raises bare Exceptions for bad URLs
            raise ValueError(f"MAVLink endpoint {url!r} could not be opened: {exc}") from exc
        self.conn.mav.robust_parsing = True
        self.signing = signing
        if signing is not None:
            signing.install(self.conn)
        self.sent = 0
        self.received = 0
        self.bad_data = 0
        self._tlog = open(tlog_path, "wb") if tlog_path else None  # noqa: SIM115 (closed in close())
        self._t_us = 0

    def set_time_us(self, t_us: int) -> None:
        self._t_us = t_us
        if self.signing is not None:
            self.signing.tick()

    def send(self, msg, compid: int = COMPONENT_AUTOPILOT) -> None:
        mav = self.conn.mav
        mav.srcComponent = compid
        try:
            mav.send(msg)
        except OSError as exc:  # no peer yet (ECONNREFUSED on udpout); the count still advances
            log.debug("link %s: send failed: %s", self.url, exc)
        self.sent += 1
        if self._tlog is not None:
            self._tlog.write(struct.pack(">Q", self._t_us) + msg.get_msgbuf())

    def poll(self, timeout_s: float = 0.0) -> list:
        """Every complete message now buffered (waits up to ``timeout_s`` for the first byte)."""
        if timeout_s > 0.0:
            fd = self.fileno()
            if fd is not None:
                select.select([fd], [], [], timeout_s)
        out = []
        while True:
            try:
                m = self.conn.recv_msg()
            except (OSError, mavutil.mavlink.MAVError) as exc:
                self.bad_data += 1
                log.debug("link %s: receive error: %s", self.url, exc)
                continue
            if m is None:
                return out
            if m.get_type() == "BAD_DATA":
                self.bad_data += 1
                continue
            self.received += 1
            if self._tlog is not None:
                self._tlog.write(struct.pack(">Q", self._t_us) + m.get_msgbuf())
            out.append(m)

    def fileno(self) -> int | None:
        """The socket's (or serial port's) file descriptor (to wait on several links at once), None where there is none."""
        port = getattr(self.conn, "port", None)
        try:
            return port.fileno() if port is not None else None
        except (OSError, ValueError):
            return None

    def close(self) -> None:
        if self.signing is not None:
            self.signing.close()
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None
        self.conn.close()
