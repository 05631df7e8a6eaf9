"""Conformance checks for the companion's plug-ins, in the spirit of Gymnasium's ``check_env``.

:func:`check_frame_source` and :func:`check_vehicle_link` drive one frame source or vehicle link
through its contract (:mod:`companion.sources.base`, :mod:`companion.vehicle.base`) and raise
:class:`ConformanceError` naming the first rule it broke. A new camera or vehicle backend passes
them before the companion uses it; the tests run them over every kind that can run on a CI box.

Neither check reads a clock or sleeps: the caller's ``advance`` moves the world on between polls
(a virtual clock, a published frame, a fake autopilot's heartbeat), and the times handed to a
vehicle link are the checker's own, so a link that stamps with a clock of its own is caught.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from companion.control import GimbalSetpoint, VelocitySetpoint
from companion.sources.base import Frame, FrameSource, SourceStats
from companion.vehicle.base import FollowTargetFix, LinkError, VehicleLink, VehicleState

__all__ = ["ConformanceError", "check_frame_source", "check_vehicle_link"]

#: what VehicleState.autopilot may say
AUTOPILOT_NAMES = ("px4", "ardupilot", "generic", "unknown")


class ConformanceError(AssertionError):
    """A plug-in broke its contract; the message names the plug-in and the rule."""


def _require(ok: bool, who: object, rule: str) -> None:
    if not ok:
        raise ConformanceError(f"{type(who).__name__}: {rule}")


# ----- frame sources ------------------------------------------------------------------------------------
def _check_frame(source: FrameSource, f: object, last_index: int | None) -> Frame:
    _require(isinstance(f, Frame), source, f"poll() must return Frame objects, got {type(f).__name__}")
    assert isinstance(f, Frame)
    _require(isinstance(f.frame_index, (int, np.integer)), source, "frame_index must be an integer")
    _require(
        last_index is None or f.frame_index > last_index,
        source,
        f"frame indices must increase: {f.frame_index} after {last_index}",
    )
    _require(
        isinstance(f.t_capture_s, float) and math.isfinite(f.t_capture_s),
        source,
        f"frame {f.frame_index}: t_capture_s must be a finite float, got {f.t_capture_s!r}",
    )
    img = f.image
    _require(
        isinstance(img, np.ndarray) and img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3,
        source,
        f"frame {f.frame_index}: the image must be H x W x 3 uint8 (BGR), got "
        f"{getattr(img, 'dtype', type(img).__name__)} {getattr(img, 'shape', '')}",
    )
    _require(img.size > 0, source, f"frame {f.frame_index}: empty image")
    _require(
        source.expected_hw is not None and tuple(img.shape[:2]) == tuple(source.expected_hw),
        source,
        f"frame {f.frame_index}: image {img.shape[:2]} is not the source's size {source.expected_hw}",
    )
    h = f.header
    if h is not None:
        _require(
            (h.frame_index, h.width_px, h.height_px) == (f.frame_index, f.width_px, f.height_px),
            source,
            f"frame {f.frame_index}: its header says frame {h.frame_index}, {h.width_px} x {h.height_px}",
        )
    return f


def check_frame_source(
    source: FrameSource,
    advance: Callable[[], object] | None = None,
    *,
    min_frames: int = 1,
    max_polls: int = 1000,
) -> list[Frame]:
    """Poll ``source`` until it delivered ``min_frames`` frames (or ran out), calling ``advance``
    before each further poll, and check the :class:`FrameSource` contract on what it did:

    * ``poll()`` returns a list of :class:`Frame`, oldest first, frame indices increasing across
      polls, finite capture times, H x W x 3 uint8 images of the source's ``expected_hw``, and a
      header (when there is one) that describes its frame;
    * ``stats`` counts every frame: of those received since the check began, each one was either
      delivered or skipped for a reason;
    * ``live`` and ``exhausted()`` are booleans; an exhausted source delivers nothing more.

    Returns the frames delivered, for the caller's own checks of their content.
    """
    _require(isinstance(source, FrameSource), source, "must be a companion.sources.base.FrameSource")
    _require(isinstance(source.stats, SourceStats), source, "stats must be a SourceStats")
    _require(isinstance(source.live, bool), source, "live must be a bool")
    s0 = (source.stats.received, source.stats.delivered, source.stats.skipped_total)
    frames: list[Frame] = []
    last: int | None = None
    for k in range(max_polls):
        if k > 0 and advance is not None:
            advance()
        got = source.poll()
        _require(isinstance(got, list), source, f"poll() must return a list, got {type(got).__name__}")
        for f in got:
            frames.append(_check_frame(source, f, last))
            last = frames[-1].frame_index
        done = source.exhausted()
        _require(isinstance(done, bool), source, "exhausted() must return a bool")
        if done:
            _require(source.poll() == [], source, "an exhausted source must deliver nothing more")
            break
        if len(frames) >= min_frames:
            break
    _require(
        len(frames) >= min_frames,
        source,
        f"delivered {len(frames)} of the {min_frames} frames asked for in {max_polls} polls",
    )
    st = source.stats
    received, delivered, skipped = st.received - s0[0], st.delivered - s0[1], st.skipped_total - s0[2]
    _require(
        delivered == len(frames),
        source,
        f"stats.delivered counted {delivered} frames, poll() returned {len(frames)}",
    )
    _require(
        received == delivered + skipped,
        source,
        f"stats: {received} received but {delivered} delivered + {skipped} skipped",
    )
    return frames


# ----- vehicle links ------------------------------------------------------------------------------------
def _refused(link: VehicleLink, what: str, send: Callable[[], object]) -> None:
    """``send()`` must raise LinkError and send nothing."""
    n0 = link.n_sent
    try:
        send()
    except LinkError:
        pass
    except Exception as exc:  # the contract's error type is LinkError; anything else breaks a loop
        raise ConformanceError(
            f"{type(link).__name__}: {what} must raise LinkError, raised {type(exc).__name__}: {exc}"
        ) from exc
    else:
        raise ConformanceError(f"{type(link).__name__}: {what} must raise LinkError, it was sent")
    _require(link.n_sent == n0, link, f"{what}: refused, but n_sent went from {n0} to {link.n_sent}")


def check_vehicle_link(
    link: VehicleLink,
    advance: Callable[[], object] | None = None,
    *,
    t0_s: float = 1000.0,
    dt_s: float = 0.01,
    max_polls: int = 1000,
) -> None:
    """Check the :class:`VehicleLink` contract on ``link``.

    Without a peer: the state is a :class:`VehicleState`, the counters integers; ``poll`` and
    ``heartbeat`` run with nothing to read; a non-finite velocity, gimbal or FOLLOW_TARGET
    setpoint is refused with :class:`LinkError` and not counted as sent; ``engaged`` is a bool
    and ``disengage`` may be called at any time.

    With ``advance`` (it makes an autopilot peer send its heartbeat and telemetry; called
    before each further poll, up to ``max_polls``): the link sees the heartbeat, stamped with
    the time passed to that ``poll`` (``t0_s + k * dt_s``: a link never reads a clock of its own),
    names the autopilot, and counts one sent message per velocity setpoint.
    """
    _require(isinstance(link, VehicleLink), link, "must be a companion.vehicle.base.VehicleLink")
    _require(isinstance(link.state, VehicleState), link, "state must be a VehicleState")
    for name in ("n_sent", "n_received"):
        v = getattr(link, name)
        _require(isinstance(v, int) and v >= 0, link, f"{name} must be a count (int >= 0), got {v!r}")
    t = t0_s
    link.poll(t)
    n0 = link.n_sent
    link.heartbeat(t)
    _require(link.n_sent >= n0, link, "n_sent must never go down")
    nan = math.nan
    _refused(
        link, "a non-finite velocity setpoint", lambda: link.send_velocity(VelocitySetpoint(nan, 0, 0, 0), t)
    )
    _refused(
        link,
        "a non-finite gimbal setpoint",
        lambda: link.send_gimbal(GimbalSetpoint("rate", pitch_rate_rad_s=nan, yaw_rate_rad_s=0.0), t),
    )
    _refused(
        link,
        "a non-finite FOLLOW_TARGET",
        lambda: link.send_follow_target(FollowTargetFix(nan, 8.0, 400.0), t),
    )
    _require(isinstance(link.engaged, bool), link, "engaged must be a bool")
    link.disengage()
    if advance is None:
        return
    st = link.state
    before = st.t_last_heartbeat_s  # a heartbeat may have come with the first poll already
    for k in range(1, max_polls + 1):
        advance()
        t = t0_s + k * dt_s
        link.poll(t)
        if st.t_last_heartbeat_s not in (None, before):
            break
    _require(st.t_last_heartbeat_s not in (None, before), link, f"no heartbeat seen in {max_polls} polls")
    _require(
        st.t_last_heartbeat_s == t,
        link,
        f"the heartbeat is stamped {st.t_last_heartbeat_s!r}, not the poll's time {t!r} (a clock of its own?)",
    )
    _require(
        st.autopilot in AUTOPILOT_NAMES,
        link,
        f"state.autopilot {st.autopilot!r} is not one of {AUTOPILOT_NAMES}",
    )
    n0 = link.n_sent
    link.send_velocity(VelocitySetpoint.zero(), t)
    _require(link.n_sent == n0 + 1, link, f"one velocity setpoint counted {link.n_sent - n0} sent messages")
    _require(isinstance(link.engaged, bool), link, "engaged must be a bool")
