"""The runner's ground-station side: pymavlink links to the autopilot and to the camera component.

Two UDP listeners (``udpin``): one where the simulator's autopilot sends its GCS stream, one where
the companion's MAVLink camera component (component 100) sends its own. Each link replies to the
address its peer sends from, so commands for the autopilot and for the camera never cross. With a
signing key both links sign what they send (signing link ids 3 and 4, the timestamps from the
runner's clock at each heartbeat) and drop unsigned or wrongly signed messages, counted in
:attr:`GcsLink.n_rejected_unsigned`.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from companion.mavlink_ids import COMPONENT_CAMERA
from pvtpp.clock import Clock

__all__ = ["AckResult", "GcsLink", "MissionError"]

log = logging.getLogger(__name__)

GCS_SYSID = 255
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER, what ground stations use
AUTOPILOT_COMPID = 1

MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_CAMERA_TRACK_RECTANGLE = 2005
MAV_CMD_CAMERA_STOP_TRACKING = 2010
CAMERA_TRACKING_IMAGE_STATUS_ID = 275


class MissionError(RuntimeError):
    """The mission cannot go on (no heartbeat, a command refused, the simulation stalled...)."""


@dataclass(frozen=True)
class AckResult:
    command: int
    result: int
    source: tuple[int, int]

    @property
    def accepted(self) -> bool:
        return self.result == 0  # MAV_RESULT_ACCEPTED


@dataclass
class _Peer:
    sysid: int | None = None
    compid: int | None = None
    last_heartbeat_s: float = -math.inf


@dataclass
class LinkState:
    """Everything the links learned, for decisions and for the run record."""

    acks: list[AckResult] = field(default_factory=list)
    statustexts: list[str] = field(default_factory=list)
    camera_status: int | None = None  # last CAMERA_TRACKING_IMAGE_STATUS.tracking_status
    camera_status_counts: dict[int, int] = field(default_factory=dict)
    local_position_ned_m: tuple[float, float, float] | None = None
    landed_state: int | None = None
    armed: bool | None = None


class GcsLink:
    """Both GCS links; :meth:`poll` drains them without blocking."""

    def __init__(
        self, autopilot_url: str, camera_url: str, clock: Clock, signing_key: str | None = None
    ) -> None:
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self._mavutil = mavutil
        self.clock = clock
        self.autopilot = mavutil.mavlink_connection(
            autopilot_url, source_system=GCS_SYSID, source_component=GCS_COMPID, dialect="common"
        )
        self.camera = mavutil.mavlink_connection(
            camera_url, source_system=GCS_SYSID, source_component=GCS_COMPID, dialect="common"
        )
        self.signing: list[Any] = []
        if signing_key is not None:
            from companion.mavlink_signing import LinkSigning, load_signing_key

            key = load_signing_key(signing_key)
            for link_id, conn, name in (
                (3, self.autopilot, "GCS autopilot link"),
                (4, self.camera, "GCS camera link"),
            ):
                s = LinkSigning(key, clock, link_id=link_id, name=name)
                s.install(conn)
                self.signing.append(s)
        self.ap_peer = _Peer()
        self.cam_peer = _Peer()
        self.state = LinkState()
        self.sent_to_autopilot = 0
        self._last_hb_s = -math.inf
        #: send GCS heartbeats on the wall clock from poll(); lockstep sends them on ticks instead
        self.auto_heartbeat = True
        self.camera_heartbeats = 0
        self.on_message: Callable[[Any], None] | None = None

    # ----- receive -------------------------------------------------------------------------------
    def poll(self) -> int:
        n = 0
        for conn, peer, want_comp in (
            (self.autopilot, self.ap_peer, AUTOPILOT_COMPID),
            (self.camera, self.cam_peer, COMPONENT_CAMERA),
        ):
            while True:
                msg = conn.recv_match(blocking=False)
                if msg is None:
                    break
                n += 1
                self._handle(msg, peer, want_comp)
        now = self.clock.now_s()
        if self.auto_heartbeat and now - self._last_hb_s >= 1.0:
            self._last_hb_s = now
            self.heartbeat()
        return n

    def fds(self) -> list[int]:
        """The links' sockets, readable when a datagram came in (what a wait may sleep on)."""
        return [c.fd for c in (self.autopilot, self.camera) if getattr(c, "fd", None) is not None]

    @property
    def n_rejected_unsigned(self) -> int:
        """Messages dropped for a missing or wrong signature (0 without a key)."""
        return sum(s.n_rejected for s in self.signing)

    def heartbeat(self) -> None:
        for s in self.signing:
            s.tick()
        for conn in (self.autopilot, self.camera):
            if self._peer_known(conn):
                conn.mav.heartbeat_send(6, 8, 0, 0, 4)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, active
                if conn is self.autopilot:
                    self.sent_to_autopilot += 1

    def _peer_known(self, conn: Any) -> bool:
        return bool(getattr(conn, "clients", None)) or getattr(conn, "last_address", None) is not None

    def _handle(self, msg: Any, peer: _Peer, want_comp: int) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype == "HEARTBEAT" and src[1] == want_comp:
            peer.sysid, peer.compid = src
            peer.last_heartbeat_s = self.clock.now_s()
            if want_comp == AUTOPILOT_COMPID:
                self.state.armed = bool(msg.base_mode & 128)
            else:
                self.camera_heartbeats += 1
                log.debug("camera heartbeat %d", self.camera_heartbeats)
        elif mtype == "COMMAND_ACK":
            self.state.acks.append(AckResult(int(msg.command), int(msg.result), src))
        elif mtype == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
            self.state.statustexts.append(f"{src[0]}/{src[1]}: {text.rstrip(chr(0))}")
            log.info("STATUSTEXT %s/%s: %s", src[0], src[1], text)
        elif mtype == "CAMERA_TRACKING_IMAGE_STATUS":
            st = int(msg.tracking_status)
            self.state.camera_status = st
            self.state.camera_status_counts[st] = self.state.camera_status_counts.get(st, 0) + 1
        elif mtype == "LOCAL_POSITION_NED":
            self.state.local_position_ned_m = (float(msg.x), float(msg.y), float(msg.z))
        elif mtype == "EXTENDED_SYS_STATE":
            self.state.landed_state = int(msg.landed_state)
        if self.on_message is not None:
            self.on_message(msg)

    def have_autopilot(self) -> bool:
        return self.ap_peer.sysid is not None

    def have_camera(self) -> bool:
        return self.cam_peer.sysid is not None

    def ack_for(self, command: int, comp: int, since: int = 0) -> AckResult | None:
        for a in self.state.acks[since:]:
            if a.command == command and a.source[1] == comp:
                return a
        return None

    # ----- send ----------------------------------------------------------------------------------
    def _command(self, conn: Any, peer: _Peer, command: int, params: list[float]) -> int:
        if peer.sysid is None:
            raise MissionError(f"command {command}: no heartbeat from its target yet")
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        conn.mav.command_long_send(peer.sysid, peer.compid, command, 0, *p)
        if conn is self.autopilot:
            self.sent_to_autopilot += 1
        return len(self.state.acks)

    def arm(self) -> int:
        return self._command(self.autopilot, self.ap_peer, MAV_CMD_COMPONENT_ARM_DISARM, [1.0])

    def takeoff(self, altitude_m: float) -> int:
        return self._command(
            self.autopilot,
            self.ap_peer,
            MAV_CMD_NAV_TAKEOFF,
            [0, 0, 0, math.nan, math.nan, math.nan, altitude_m],
        )

    def land(self) -> int:
        return self._command(
            self.autopilot, self.ap_peer, MAV_CMD_NAV_LAND, [0, 0, 0, math.nan, math.nan, math.nan, 0]
        )

    def request_tracking_status(self, rate_hz: float = 10.0) -> int:
        return self._command(
            self.camera,
            self.cam_peer,
            MAV_CMD_SET_MESSAGE_INTERVAL,
            [CAMERA_TRACKING_IMAGE_STATUS_ID, 1e6 / rate_hz],
        )

    def track_rectangle(self, x1: float, y1: float, x2: float, y2: float, camera_id: int = 0) -> int:
        """Normalised top-left and bottom-right corners (0..1, origin top-left)."""
        return self._command(
            self.camera, self.cam_peer, MAV_CMD_CAMERA_TRACK_RECTANGLE, [x1, y1, x2, y2, camera_id]
        )

    def stop_tracking(self, camera_id: int = 0) -> int:
        return self._command(self.camera, self.cam_peer, MAV_CMD_CAMERA_STOP_TRACKING, [camera_id])

    def close(self) -> None:
        for conn in (self.autopilot, self.camera):
            try:
                conn.close()
            except OSError as exc:
                log.debug("closing MAVLink link: %s", exc)
