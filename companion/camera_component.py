"""The MAVLink camera component (component 100, MAV_TYPE_CAMERA) that lets a GCS drive tracking.

QGroundControl / MAVProxy find it by its heartbeat and its CAMERA_INFORMATION (sent on
MAV_CMD_REQUEST_MESSAGE(259), flags HAS_TRACKING_POINT | HAS_TRACKING_RECTANGLE). Commands:

* MAV_CMD_CAMERA_TRACK_RECTANGLE (p1, p2 top-left; p3, p4 bottom-right, normalised 0..1 with the
  origin top-left; p5 camera id) and MAV_CMD_CAMERA_TRACK_POINT (p1 x, p2 y, p3 radius; p4 camera
  id) start tracking; MAV_CMD_CAMERA_STOP_TRACKING (p1 camera id) stops it.
* MAV_CMD_SET_MESSAGE_INTERVAL(275, interval_us) sets the CAMERA_TRACKING_IMAGE_STATUS rate
  (0 or -1 stops it; 1 us .. 1 h); MAV_CMD_REQUEST_MESSAGE(275) sends one now.

Each arrives as COMMAND_LONG or COMMAND_INT (params 5/6 read as
:func:`companion.command_params.command_params` says) and is ACKed the same way. One handler per
command (``_handlers``) checks every parameter it reads: a coordinate outside 0..1 or not finite, a
zero-area or inverted rectangle, a radius outside 0..1, a camera id that is not ours, a message id
or an interval that is not a finite number in range are answered MAV_RESULT_DENIED plus a
STATUSTEXT saying why; a handler that raises anyway is answered FAILED and the poll goes on. A valid TRACK_RECTANGLE / TRACK_POINT is *not* answered here: it is handed
to the owner, which starts tracking (or cannot) and then calls :meth:`CameraComponent.answer`,
so the ACK says whether tracking actually started: ACCEPTED, TEMPORARILY_REJECTED (no frame yet,
the newest frame stale) or FAILED (the tracker's init failed), the last two with a STATUSTEXT.
A request its owner leaves unanswered is answered FAILED at the next :meth:`poll`, never dropped.
Broadcast commands it does not handle are left alone (no ACK). The component never reads a
clock: the owner passes ``now_s``.

Links: its own connection (``url``, e.g. ``udpout:GCS:14550``), or ``url="vehicle"`` with
``shared_link=`` the vehicle link, for a GCS that reaches the companion through the autopilot's
routing (serial telemetry radio): the vehicle link hands it the commands addressed to component
100 and it sends on the same connection under its own component id (counted in the link's
``n_sent``, so lockstep stays exact). Signing: on its own connection with ``signing=`` (the
``gcs.signing`` key; unsigned or wrongly signed commands are dropped and counted), on the shared
link with the vehicle link's signing state (what it sends is signed as the link's own messages).
"""

from __future__ import annotations

import collections
import logging
import math
from typing import TYPE_CHECKING

from companion.camera_requests import (
    CommandOrigin,
    StopRequest,
    TrackingReport,
    TrackOutcome,
    TrackPointRequest,
    TrackRectRequest,
)
from companion.command_params import CommandParams, command_params, whole_number
from companion.mavlink_ids import (
    COMPONENT_CAMERA,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
)
from companion.vehicle.mavlink import _mavutil

if TYPE_CHECKING:
    from companion.mavlink_signing import LinkSigning

log = logging.getLogger(__name__)

__all__ = ["CameraComponent"]  # its requests and report: companion.camera_requests


#: the largest MAVLink message id (24 bits)
MAX_MESSAGE_ID = 2**24 - 1
#: the longest status interval SET_MESSAGE_INTERVAL may set: one hour
MAX_INTERVAL_US = 3.6e9


class CameraComponent:
    def __init__(
        self,
        url: str,
        *,
        shared_link=None,
        system_id: int = 1,
        component_id: int = COMPONENT_CAMERA,
        camera_device_id: int = 0,
        status_interval_s: float = 0.0,
        width_px: int = 640,
        height_px: int = 480,
        focal_length_mm: float = 4.0,
        sensor_width_mm: float = 6.17,
        vendor: str = "pvtpp",
        model: str = "pvtpp-companion",
        signing: LinkSigning | None = None,
    ) -> None:
        mavutil = _mavutil()
        self._m = mavutil.mavlink
        self.system_id = system_id
        self._shared = shared_link
        if url == "vehicle":
            if shared_link is None or not hasattr(shared_link, "conn"):
                raise ValueError("camera component on 'vehicle' needs the pymavlink vehicle link to share")
            if signing is not None:
                raise ValueError("camera component on 'vehicle': the shared link's own signing applies")
            self.conn = shared_link.conn
            self.mav = self._m.MAVLink(self.conn, srcSystem=system_id, srcComponent=component_id)
            # our own encoder on the vehicle's connection: it signs with the link's state, or the
            # autopilot (which requires signing once the link has a key) would drop what we send
            self.signing = getattr(shared_link, "signing", None)
            if self.signing is not None:
                self.signing.share_with(self.mav)
            shared_link.camera_inbox = collections.deque()
            shared_link.camera_component_id = component_id
        else:
            self.conn = mavutil.mavlink_connection(
                url, source_system=system_id, source_component=component_id, dialect="ardupilotmega"
            )
            self.mav = self.conn.mav
            self.signing = signing
            if signing is not None:  # the GCS link's own key (``gcs.signing``)
                signing.install(self.conn)
        self.url = url
        self.component_id = component_id
        self.camera_device_id = int(camera_device_id)
        self.status_interval_s = float(status_interval_s)
        self.width_px, self.height_px = width_px, height_px
        self.focal_length_mm = focal_length_mm
        self.sensor_width_mm = sensor_width_mm
        self.vendor, self.model = vendor, model
        self._t_next_status: float | None = None
        self._t_next_heartbeat: float | None = None
        self.n_sent = 0
        self.n_bad = 0
        self.denied: list[str] = []
        self.rejected: list[str] = []  # TEMPORARILY_REJECTED and FAILED track requests, why
        self._unanswered: list[TrackRectRequest | TrackPointRequest] = []
        self.n_errors = 0  # commands whose handling raised (answered FAILED)
        self._errors_logged: set[tuple[int, str]] = set()
        m = self._m
        self._handlers = {
            m.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            m.MAV_CMD_REQUEST_CAMERA_INFORMATION: self._request_camera_information,
            m.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            m.MAV_CMD_CAMERA_TRACK_RECTANGLE: self._track_rectangle,
            m.MAV_CMD_CAMERA_TRACK_POINT: self._track_point,
            m.MAV_CMD_CAMERA_STOP_TRACKING: self._stop_tracking,
        }
        log.info("camera component %d on %s", component_id, url)

    # ----- helpers -----------------------------------------------------------------------------------
    def _count(self) -> None:
        self.n_sent += 1
        if self._shared is not None:
            self._shared.n_sent += 1

    def _recv(self):
        if self._shared is not None:
            box = self._shared.camera_inbox
            return box.popleft() if box else None
        return self.conn.recv_match(blocking=False)

    def _ack(self, cmd: CommandParams, result: int) -> None:
        self._ack_to(self._origin(cmd), result)

    def _ack_to(self, origin: CommandOrigin, result: int) -> None:
        self.mav.command_ack_send(origin.command, result, 0, 0, origin.system_id, origin.component_id)
        self._count()

    def statustext(self, text: str, severity: int | None = None) -> None:
        sev = self._m.MAV_SEVERITY_WARNING if severity is None else severity
        self.mav.statustext_send(sev, text.encode("ascii", "replace")[:50])
        self._count()

    def _deny(self, cmd: CommandParams, why: str, what: str = "track") -> None:
        log.warning("camera: command %d (%s) denied: %s", cmd.command, cmd.form, why)
        self.denied.append(why)
        self._ack(cmd, MAV_RESULT_DENIED)
        self.statustext(f"{what} denied: {why}")

    def _camera_id_ok(self, value: float) -> bool:
        return whole_number(value, 0, 255) in (0, self.camera_device_id)

    def set_image_size(self, width_px: int, height_px: int) -> None:
        self.width_px, self.height_px = int(width_px), int(height_px)

    @property
    def handled_commands(self) -> tuple[int, ...]:
        """The MAV_CMD ids this component answers (any other one addressed to it: UNSUPPORTED)."""
        return tuple(self._handlers)

    # ----- receive ----------------------------------------------------------------------------------
    def poll(self, now_s: float, report: TrackingReport | None = None) -> list[object]:
        """Handle everything that arrived; return the tracking requests, oldest first.

        Track requests (:class:`TrackRectRequest`, :class:`TrackPointRequest`) are not ACKed yet:
        the owner answers each with :meth:`answer` once it knows whether tracking started. A
        command whose handling raises is answered FAILED (counted in :attr:`n_errors`, logged
        with its traceback the first time per command and error type) and the next one is read.
        """
        for req in self._unanswered:  # the owner's bug, but the GCS still gets its answer
            log.error("camera: track request %s was never answered: FAILED", req)
            self.answer(req, now_s, "failed", "request not handled")
        self._unanswered = []
        requests: list[object] = []
        while True:
            try:
                msg = self._recv()
            except Exception as exc:  # a socket or parser error (rare with robust parsing): end the poll
                self.n_bad += 1
                log.warning("camera: receive error: %s", exc)
                return requests
            if msg is None:
                return requests
            mtype = msg.get_type()
            if mtype == "BAD_DATA":
                self.n_bad += 1
                continue
            if mtype not in ("COMMAND_LONG", "COMMAND_INT"):
                continue
            if msg.target_component not in (0, self.component_id) or msg.target_system not in (
                0,
                self.system_id,
            ):
                continue
            cmd = command_params(msg)
            try:
                req = self._command(cmd, now_s, report)
            except Exception as exc:  # one message must never end the flight
                self._failed(cmd, exc)
                continue
            if req is not None:
                requests.append(req)

    def _failed(self, cmd: CommandParams, exc: Exception) -> None:
        self.n_errors += 1
        key = (cmd.command, type(exc).__name__)
        if key not in self._errors_logged:
            self._errors_logged.add(key)
            log.error("camera: command %d raised, answered FAILED: %s", cmd.command, exc, exc_info=exc)
        else:
            log.debug("camera: command %d raised again (%d errors): %s", cmd.command, self.n_errors, exc)
        try:
            self._ack(cmd, MAV_RESULT_FAILED)
        except Exception as ack_exc:  # the link itself is failing: the count says so
            log.debug("camera: FAILED ack not sent: %s", ack_exc)

    def _command(self, cmd: CommandParams, now_s: float, report: TrackingReport | None) -> object | None:
        handler = self._handlers.get(cmd.command)
        if handler is not None:
            return handler(cmd, now_s, report)
        if cmd.target_component != 0:  # a broadcast we do not handle is someone else's
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)
        return None

    # one handler per command (see :attr:`_handlers`); each validates every parameter it reads
    def _message_id(self, cmd: CommandParams) -> int | None:
        mid = whole_number(cmd.params[0], 0, MAX_MESSAGE_ID)
        if mid is None:
            self._deny(cmd, f"message id {cmd.params[0]:g} is not one", "request")
        return mid

    def _request_message(self, cmd: CommandParams, now_s: float, report: TrackingReport | None) -> None:
        mid = self._message_id(cmd)
        if mid is None:
            return
        m = self._m
        if mid == m.MAVLINK_MSG_ID_CAMERA_INFORMATION:
            self._ack(cmd, MAV_RESULT_ACCEPTED)
            self.send_camera_information(now_s)
        elif mid == m.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS:
            self._ack(cmd, MAV_RESULT_ACCEPTED)
            self.send_status(report or TrackingReport("IDLE"))
        else:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)

    def _request_camera_information(
        self, cmd: CommandParams, now_s: float, report: TrackingReport | None
    ) -> None:
        what = whole_number(cmd.params[0], 0, 1)  # 0: no action, 1: send CAMERA_INFORMATION
        if what is None:
            self._deny(cmd, f"param1 {cmd.params[0]:g} is not 0 or 1", "request")
            return
        self._ack(cmd, MAV_RESULT_ACCEPTED)
        if what == 1:
            self.send_camera_information(now_s)

    def _set_message_interval(self, cmd: CommandParams, now_s: float, report: TrackingReport | None) -> None:
        mid = self._message_id(cmd)
        if mid is None:
            return
        if mid != self._m.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)
            return
        interval_us = cmd.params[1]
        if not math.isfinite(interval_us):
            self._deny(cmd, "interval is not finite", "request")
            return
        if interval_us not in (-1.0, 0.0) and not 1.0 <= interval_us <= MAX_INTERVAL_US:
            self._deny(cmd, f"interval {interval_us:g} us not -1, 0, 1..{MAX_INTERVAL_US:g}", "request")
            return
        self.status_interval_s = interval_us / 1e6 if interval_us > 0 else 0.0
        self._t_next_status = now_s
        self._ack(cmd, MAV_RESULT_ACCEPTED)

    def _track_rectangle(
        self, cmd: CommandParams, now_s: float, report: TrackingReport | None
    ) -> object | None:
        p = cmd.params
        if not self._camera_id_ok(p[4]):
            self._deny(cmd, f"camera id {p[4]:g} is not {self.camera_device_id}")
            return None
        coords = p[:4]
        if not all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in coords):
            self._deny(cmd, "rectangle outside 0..1")
            return None
        if coords[2] <= coords[0] or coords[3] <= coords[1]:
            self._deny(cmd, "rectangle has zero or negative area")
            return None
        w_px = (coords[2] - coords[0]) * self.width_px
        h_px = (coords[3] - coords[1]) * self.height_px
        if w_px < 2.0 or h_px < 2.0:
            self._deny(cmd, f"rectangle too small ({w_px:.1f}x{h_px:.1f} px)")
            return None
        req = TrackRectRequest(*coords, origin=self._origin(cmd))
        self._unanswered.append(req)
        return req

    def _track_point(self, cmd: CommandParams, now_s: float, report: TrackingReport | None) -> object | None:
        p = cmd.params
        if not self._camera_id_ok(p[3]):
            self._deny(cmd, f"camera id {p[3]:g} is not {self.camera_device_id}")
            return None
        if not all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in p[:3]):
            self._deny(cmd, "point or radius outside 0..1")
            return None
        req = TrackPointRequest(p[0], p[1], p[2], origin=self._origin(cmd))
        self._unanswered.append(req)
        return req

    def _stop_tracking(
        self, cmd: CommandParams, now_s: float, report: TrackingReport | None
    ) -> object | None:
        if not self._camera_id_ok(cmd.params[0]):
            self._deny(cmd, f"camera id {cmd.params[0]:g} is not {self.camera_device_id}")
            return None
        self._ack(cmd, MAV_RESULT_ACCEPTED)
        self._t_next_status = now_s
        return StopRequest()

    @staticmethod
    def _origin(cmd: CommandParams) -> CommandOrigin:
        return CommandOrigin(cmd.command, cmd.source_system, cmd.source_component)

    def answer(
        self,
        request: TrackRectRequest | TrackPointRequest,
        now_s: float,
        outcome: TrackOutcome,
        why: str = "",
    ) -> None:
        """ACK a track request from :meth:`poll` with what happened to it.

        ``accepted``: tracking started (the status is sent at once); ``temporarily_rejected``:
        try again later (no frame yet, stale frames); ``failed``: it was tried and failed (the
        tracker's init raised). The last two send a STATUSTEXT with ``why``.
        """
        self._unanswered = [r for r in self._unanswered if r is not request]
        origin = request.origin
        result = {
            "accepted": MAV_RESULT_ACCEPTED,
            "temporarily_rejected": MAV_RESULT_TEMPORARILY_REJECTED,
            "failed": MAV_RESULT_FAILED,
        }[outcome]
        if origin is not None:
            self._ack_to(origin, result)
        if outcome == "accepted":
            self._t_next_status = now_s
            return
        log.warning("camera: track request %s: %s", outcome.replace("_", " "), why)
        self.rejected.append(why)
        word = "rejected" if outcome == "temporarily_rejected" else "failed"
        self.statustext(f"track {word}: {why}")

    # ----- send --------------------------------------------------------------------------------------
    def heartbeat(self) -> None:
        m = self._m
        if self.signing is not None:
            self.signing.tick()
        self.mav.heartbeat_send(m.MAV_TYPE_CAMERA, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE)
        self._count()

    def send_camera_information(self, now_s: float) -> None:
        m = self._m
        flags = m.CAMERA_CAP_FLAGS_HAS_TRACKING_POINT | m.CAMERA_CAP_FLAGS_HAS_TRACKING_RECTANGLE
        sensor_h = self.sensor_width_mm * self.height_px / max(self.width_px, 1)
        self.mav.camera_information_send(
            int(now_s * 1000) & 0xFFFFFFFF,
            list(self.vendor.encode()[:32].ljust(32, b"\0")),
            list(self.model.encode()[:32].ljust(32, b"\0")),
            1,
            self.focal_length_mm,
            self.sensor_width_mm,
            sensor_h,
            self.width_px,
            self.height_px,
            0,
            flags,
            0,
            b"",
            0,
            self.camera_device_id,
        )
        self._count()

    def send_status(self, report: TrackingReport) -> None:
        m = self._m
        status = {
            "IDLE": m.CAMERA_TRACKING_STATUS_FLAGS_IDLE,
            "ACTIVE": m.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE,
            "COASTING": m.CAMERA_TRACKING_STATUS_FLAGS_COASTING,
            "ERROR": m.CAMERA_TRACKING_STATUS_FLAGS_ERROR,
        }[report.status]
        mode = {
            "none": m.CAMERA_TRACKING_MODE_NONE,
            "point": m.CAMERA_TRACKING_MODE_POINT,
            "rectangle": m.CAMERA_TRACKING_MODE_RECTANGLE,
        }[report.mode]
        nan = math.nan
        px = py = rad = tx = ty = bx = by = nan
        data = 0
        b = report.box
        if b is not None and b.is_finite() and report.width_px > 0 and report.height_px > 0:
            w, h = float(report.width_px), float(report.height_px)
            tx, ty, bx, by = b.x_px / w, b.y_px / h, (b.x_px + b.w_px) / w, (b.y_px + b.h_px) / h
            px, py = b.cx_px / w, b.cy_px / h
            rad = max(b.w_px, b.h_px) / 2.0 / w
            data = m.CAMERA_TRACKING_TARGET_DATA_IN_STATUS
        self.mav.camera_tracking_image_status_send(
            status, mode, data, px, py, rad, tx, ty, bx, by, self.camera_device_id
        )
        self._count()

    def tick(self, now_s: float, report: TrackingReport) -> None:
        """Heartbeat at 1 Hz and the tracking status at the requested interval."""
        if self._t_next_heartbeat is None or now_s >= self._t_next_heartbeat:
            self.heartbeat()
            self._t_next_heartbeat = (
                now_s + 1.0 if self._t_next_heartbeat is None else self._t_next_heartbeat + 1.0
            )
            if self._t_next_heartbeat <= now_s:
                self._t_next_heartbeat = now_s + 1.0
        due = self._t_next_status is None or now_s >= self._t_next_status
        if self.status_interval_s > 0 and due:
            self.send_status(report)
            nxt = (self._t_next_status or now_s) + self.status_interval_s
            self._t_next_status = nxt if nxt > now_s else now_s + self.status_interval_s

    def close(self) -> None:
        if self._shared is None:
            if self.signing is not None:
                self.signing.close()
            self.conn.close()
