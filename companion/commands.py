"""Track and stop commands (from a GCS through the camera component, or the companion's own
auto-start) and what each is answered.

A track command starts the tracker on the newest frame: ``accepted`` once the tracker was
initialised on it; ``temporarily_rejected`` when there is no frame yet or the newest one is older
than ``tracking.max_frame_age_s`` (nothing changes; the GCS may ask again); ``failed`` when the
tracker's init raised (a track in progress is stopped: its tracker state is gone). The camera
component turns the outcome into the COMMAND_ACK's MAV_RESULT
(:meth:`~companion.camera_component.CameraComponent.answer`). A stop command ends tracking and
holds at once (zero velocity and the gimbal held, not at the next control period).

The functions act on a :class:`~companion.app.Companion`, whose methods of the same names call them.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from companion.camera_requests import StopRequest, TrackOutcome, TrackPointRequest, TrackRectRequest
from companion.sources.base import Frame
from pvtpp.types import Box

if TYPE_CHECKING:
    from companion.app import Companion

log = logging.getLogger(__name__)

__all__ = ["frame_problem", "handle_request", "request_stop", "request_track", "start_track"]


def frame_problem(newest: Frame | None, now_s: float, max_frame_age_s: float) -> str | None:
    """Why tracking cannot start now (no frame yet, the newest one stale), or None."""
    if newest is None:
        return "no video frame yet"
    age = now_s - newest.t_capture_s
    if age > max_frame_age_s:
        return f"newest frame is {age:.1f} s old"
    return None


def _end_track(c: Companion, now_s: float, why: str) -> None:
    """Tracking state to idle; a vehicle being commanded is told to hold at once."""
    c.supervisor.stop(now_s, why)
    c.track_mode = "none"
    if c.policy.commanding and c.watchdog.ok:
        c.policy.hold(now_s, c.newest)  # zero velocity at once, not at the next control period
    c.supervisor.stop_pending = False


def start_track(c: Companion, box: Box, now_s: float, mode: str = "rectangle") -> tuple[TrackOutcome, str]:
    """Start tracking ``box`` on the newest frame: ``(outcome, why)`` (see the module docstring)."""
    problem = frame_problem(c.newest, now_s, c.config.tracking.max_frame_age_s)
    if problem is not None:
        return "temporarily_rejected", problem
    frame = c.newest
    box = box.clipped(frame.width_px, frame.height_px)
    try:
        c.pipeline.start(frame, box)
    except Exception as exc:  # a tracker's init may raise anything; the GCS must hear of it
        log.warning("tracker init on frame %d failed: %s", frame.frame_index, exc, exc_info=True)
        c.pipeline.stop()
        if c.supervisor.following:
            _end_track(c, now_s, "tracker init failed")
        return "failed", f"tracker init: {exc}"
    c.stats.track_requests += 1
    c.track_mode = mode
    c.policy.new_track()
    c.vehicle.disengage()  # a new tracking session is a new engagement (mode handshake)
    c.supervisor.start(now_s)
    return "accepted", ""


def request_track(c: Companion, box: Box, now_s: float, mode: str = "rectangle") -> bool:
    """:func:`start_track`, saying why on the camera link when it did not start."""
    outcome, why = start_track(c, box, now_s, mode)
    if outcome != "accepted":
        log.warning("track request %s: %s", outcome.replace("_", " "), why)
        c.say(f"track {'rejected' if outcome == 'temporarily_rejected' else 'failed'}: {why}"[:50])
    return outcome == "accepted"


def request_stop(c: Companion, now_s: float, why: str = "stop command") -> None:
    c.stats.stop_requests += 1
    c.pipeline.stop()
    _end_track(c, now_s, why)


def handle_request(c: Companion, req: object, now_s: float) -> None:
    """One request from the camera component's poll: stop, or track (answered with its outcome)."""
    if isinstance(req, StopRequest):
        request_stop(c, now_s)
        return
    if not isinstance(req, (TrackRectRequest, TrackPointRequest)):
        return
    frame = c.newest
    if frame is None:
        outcome, why = "temporarily_rejected", "no video frame yet"
    else:
        mode = "rectangle" if isinstance(req, TrackRectRequest) else "point"
        outcome, why = start_track(c, req.to_box(frame.width_px, frame.height_px), now_s, mode)
    c.camera.answer(req, now_s, outcome, why)
