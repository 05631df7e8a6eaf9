"""The camera's attitude at a frame's exposure from telemetry, for frames without attitude headers.

A real camera (V4L2, CSI, MJPEG, RTSP) sends pixels only. The simulator's frame header carries the
vehicle and gimbal attitude at exposure; without it the companion rebuilds them from what the
autopilot streams anyway: ``ATTITUDE`` (the vehicle's roll, pitch, yaw and body rates) and the
gimbal device's ``GIMBAL_DEVICE_ATTITUDE_STATUS`` (its quaternion: roll and pitch against the
horizon, yaw in the vehicle frame or, by its flags, in the earth frame), plus
``LOCAL_POSITION_NED`` for the vehicle's position. :class:`TelemetryAttitude` keeps each stream's
recent samples with their own time stamps, mapped onto the companion's clock, and answers for a
capture time:

* between two samples: the attitudes are **slerped** (quaternions, so yaw through north and any
  roll / pitch interpolate along the shortest rotation) and the position interpolated linearly;
* after the newest sample (the usual case: a frame is handled as soon as it arrives and the
  telemetry of its exposure may still be on its way): extrapolated with the sample's rates (body
  rates turned into Euler rates; the position with its velocity) for at most
  ``max_extrapolation_s``, then the newest sample held up to ``max_age_s``; older: nothing.

Time stamps: ``time_boot_ms`` is the sender's clock. ``stamp="sender"`` takes it as the
companion's time (lockstep, where the simulator's clock is the companion's); ``"synced"`` maps the autopilot's
with its TIMESYNC offset once the link has one (:mod:`companion.vehicle.timesync`: round trip / 2,
so the link's one-way delay is not left in), and otherwise, and the gimbal device's (it keeps its
own boot clock), with :class:`~companion.sources.stamps.CaptureSync` (the smallest arrival - sent
offset; one per sender). A sample older than the newest one of
its stream means the sender restarted: the stream starts again.

:meth:`TelemetryAttitude.header_for` writes the result as a :class:`~companion.wire.FrameHeader`
with the same angle conventions the simulator's headers use (gimbal angles relative to the body,
so ``CameraPose.from_header`` sums them back to the camera's attitude), so ego-motion compensation,
the target's ground state and the pose read it as they read a header. With no gimbal status at
all the camera is taken as fixed to the body.
"""

from __future__ import annotations

import bisect
import logging
import math
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

from companion.sources.stamps import CaptureSync
from companion.wire import CameraIntrinsics, FrameEncoding, FrameHeader
from pvtpp.geo import euler_to_quaternion as euler_to_quat

log = logging.getLogger(__name__)

__all__ = [
    "ATTITUDE_SOURCE_RECORD",
    "AttitudeSample",
    "AttitudeSeries",
    "PositionSample",
    "PositionSeries",
    "TelemetryAttitude",
    "euler_rates_from_body",
    "euler_to_quat",
    "gimbal_yaw_in_earth_frame",
    "quat_to_euler",
    "quat_to_euler_deg",
    "slerp",
]

#: the flight-log record written when the frames' attitude source changes:
#: ``{"type": "attitude_source", "frame_index": ..., "source": "header" | "telemetry" | "none"}``
#: (a flight whose frames all carry their attitude, as the simulator's, writes none)
ATTITUDE_SOURCE_RECORD = "attitude_source"

if TYPE_CHECKING:  # annotations only: not evaluated at import (the onboard part runs on Python 3.8)
    from companion.vehicle.timesync import Timesync

    Quat = tuple[float, float, float, float]  # (w, x, y, z)
    Vec3 = tuple[float, float, float]
    How = Literal["interpolated", "extrapolated", "held"]


def quat_to_euler(q: Quat) -> Vec3:
    """A quaternion (w, x, y, z; any norm) to Z-Y-X (roll, pitch, yaw) radians."""
    n = math.sqrt(sum(v * v for v in q))
    w, x, y, z = (v / n for v in q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_to_euler_deg(q: Quat) -> Vec3:
    """:func:`quat_to_euler` in degrees."""
    roll, pitch, yaw = quat_to_euler(tuple(float(v) for v in q))  # type: ignore[arg-type]
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


def slerp(q0: Quat, q1: Quat, f: float) -> Quat:
    """Spherical linear interpolation from ``q0`` (f = 0) to ``q1`` (f = 1), the shorter way."""
    dot = sum(a * b for a, b in zip(q0, q1))
    if dot < 0.0:  # q and -q are the same rotation: go the short way
        q1 = (-q1[0], -q1[1], -q1[2], -q1[3])
        dot = -dot
    if dot > 0.9995:  # nearly equal: linear, then normalised
        q = tuple(a + f * (b - a) for a, b in zip(q0, q1))
    else:
        th = math.acos(min(1.0, dot))
        s0, s1 = math.sin((1 - f) * th) / math.sin(th), math.sin(f * th) / math.sin(th)
        q = tuple(s0 * a + s1 * b for a, b in zip(q0, q1))
    n = math.sqrt(sum(v * v for v in q))
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def euler_rates_from_body(roll_rad: float, pitch_rad: float, p: float, q: float, r: float) -> Vec3:
    """Body rates (p, q, r) to Z-Y-X Euler-angle rates (roll, pitch, yaw per second)."""
    sr, cr = math.sin(roll_rad), math.cos(roll_rad)
    cp = max(math.cos(pitch_rad), 1e-6)
    return (
        p + (q * sr + r * cr) * math.tan(pitch_rad),
        q * cr - r * sr,
        (q * sr + r * cr) / cp,
    )


def gimbal_yaw_in_earth_frame(flags: int, *, in_vehicle: int, in_earth: int, yaw_lock: int) -> bool:
    """Whether a GIMBAL_DEVICE_ATTITUDE_STATUS quaternion's yaw is against north (the message's
    rule: the explicit frame flags first; neither set, YAW_LOCK means the earth frame)."""
    if flags & in_vehicle:
        return False
    if flags & in_earth:
        return True
    return bool(flags & yaw_lock)


@dataclass(frozen=True)
class AttitudeSample:
    """One attitude at ``t_s`` (companion clock) with its Euler rates (NaN: not known)."""

    t_s: float
    q_wxyz: Quat
    euler_rates_rad_s: Vec3 = (math.nan, math.nan, math.nan)
    yaw_in_earth_frame: bool = True


@dataclass(frozen=True)
class PositionSample:
    """The vehicle's local NED position at ``t_s`` and its velocity (NaN: not known)."""

    t_s: float
    ned_m: Vec3
    vel_ned_m_s: Vec3 = (math.nan, math.nan, math.nan)


class _Series:
    """Samples of one stream, oldest first, at most ``max_samples``; a sample older than the
    newest one restarts the stream (the sender rebooted), one at the same time replaces it."""

    def __init__(self, max_samples: int, max_extrapolation_s: float, max_age_s: float) -> None:
        if not (max_samples >= 2 and 0 <= max_extrapolation_s <= max_age_s):
            raise ValueError(
                f"attitude buffer: max_samples {max_samples}, max_extrapolation_s "
                f"{max_extrapolation_s}, max_age_s {max_age_s}"
            )
        self.max_samples = int(max_samples)
        self.max_extrapolation_s = float(max_extrapolation_s)
        self.max_age_s = float(max_age_s)
        self._t: list[float] = []
        self._s: list = []

    def __len__(self) -> int:
        return len(self._s)

    @property
    def newest_t_s(self) -> float | None:
        """The newest sample's time stamp on the companion's clock (None: no sample)."""
        return self._t[-1] if self._t else None

    def add(self, sample) -> None:
        if self._t and sample.t_s < self._t[-1]:
            log.warning(
                "telemetry time went back (%.3f after %.3f): restarting the stream", sample.t_s, self._t[-1]
            )
            self._t.clear()
            self._s.clear()
        if self._t and sample.t_s == self._t[-1]:
            self._s[-1] = sample
            return
        self._t.append(sample.t_s)
        self._s.append(sample)
        if len(self._s) > self.max_samples:
            del self._t[0], self._s[0]

    def _bracket(self, t_s: float):
        """(before, after, how) around ``t_s``; after is None past the newest; None: too old / none."""
        if not self._s:
            return None
        i = bisect.bisect_right(self._t, t_s)
        if i == 0:  # before the oldest kept sample
            first = self._s[0]
            return (first, None, "held") if first.t_s - t_s <= self.max_age_s else None
        if i < len(self._s):
            return self._s[i - 1], self._s[i], "interpolated"
        last = self._s[-1]
        dt = t_s - last.t_s
        if dt <= 1e-12:
            return last, None, "interpolated"
        if dt <= self.max_extrapolation_s:
            return last, None, "extrapolated"
        return (last, None, "held") if dt <= self.max_age_s else None


class AttitudeSeries(_Series):
    def __init__(
        self, max_samples: int = 64, max_extrapolation_s: float = 0.1, max_age_s: float = 0.5
    ) -> None:
        super().__init__(max_samples, max_extrapolation_s, max_age_s)

    def at(self, t_s: float) -> tuple[Quat, bool, How] | None:
        """The attitude at ``t_s``, whether its yaw is against north, and how it was found."""
        b = self._bracket(t_s)
        if b is None:
            return None
        a, c, how = b
        if c is not None:
            if a.yaw_in_earth_frame != c.yaw_in_earth_frame:  # the gimbal changed frames: the nearer one
                near = a if t_s - a.t_s <= c.t_s - t_s else c
                return near.q_wxyz, near.yaw_in_earth_frame, how
            f = (t_s - a.t_s) / (c.t_s - a.t_s)
            return slerp(a.q_wxyz, c.q_wxyz, f), a.yaw_in_earth_frame, how
        if how == "extrapolated":
            if all(math.isfinite(v) for v in a.euler_rates_rad_s):
                dt = t_s - a.t_s
                r, p, y = quat_to_euler(a.q_wxyz)
                dr, dp, dy = a.euler_rates_rad_s
                return euler_to_quat(r + dr * dt, p + dp * dt, y + dy * dt), a.yaw_in_earth_frame, how
            how = "held"
        return a.q_wxyz, a.yaw_in_earth_frame, how


class PositionSeries(_Series):
    def __init__(
        self, max_samples: int = 64, max_extrapolation_s: float = 0.1, max_age_s: float = 0.5
    ) -> None:
        super().__init__(max_samples, max_extrapolation_s, max_age_s)

    def at(self, t_s: float) -> tuple[Vec3, How] | None:
        b = self._bracket(t_s)
        if b is None:
            return None
        a, c, how = b
        if c is not None:
            f = (t_s - a.t_s) / (c.t_s - a.t_s)
            return tuple(x + f * (y - x) for x, y in zip(a.ned_m, c.ned_m)), how  # type: ignore[return-value]
        if how == "extrapolated" and all(math.isfinite(v) for v in a.vel_ned_m_s):
            dt = t_s - a.t_s
            return tuple(x + v * dt for x, v in zip(a.ned_m, a.vel_ned_m_s)), how  # type: ignore[return-value]
        return a.ned_m, ("held" if how == "extrapolated" else how)


_HOW_RANK = ("interpolated", "extrapolated", "held")


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


class TelemetryAttitude:
    """The vehicle's attitude, the gimbal's and the vehicle's position from telemetry, each buffered
    with its time stamps (see the module docstring). Fed by the vehicle link, read per frame."""

    def __init__(self, stamp: Literal["sender", "synced"] = "synced", sync_window: int = 50) -> None:
        if stamp not in ("sender", "synced"):
            raise ValueError(f"telemetry stamps must be 'sender' or 'synced', got {stamp!r}")
        self.stamp = stamp
        self.vehicle = AttitudeSeries()
        self.gimbal = AttitudeSeries()
        self.position = PositionSeries()
        self._sync = {name: CaptureSync(sync_window) for name in ("vehicle", "gimbal", "position")}
        self._last_sent = {name: -math.inf for name in self._sync}
        #: the autopilot's clock from TIMESYNC (:class:`companion.vehicle.timesync.Timesync`, set by
        #: the link that has one): maps the autopilot's stamps once it has a reply
        self.timesync: Timesync | None = None
        #: how the attitude of each frame was found ("interpolated", "extrapolated", "held", "missing")
        self.counts: Counter[str] = Counter()

    def _time(self, name: str, t_sent_s: float, t_arrival_s: float) -> float:
        if self.stamp == "sender":
            return t_sent_s
        sync = self._sync[name]
        if t_sent_s < self._last_sent[name]:
            sync.reset()  # the sender rebooted: its clock starts again
        self._last_sent[name] = t_sent_s
        mapped = sync.stamp(t_arrival_s, t_sent_s)
        if self.timesync is not None and name != "gimbal":  # the gimbal device keeps its own clock
            synced = self.timesync.to_local(t_sent_s)
            if synced is not None:
                return min(synced, t_arrival_s)  # never later than its arrival
        return mapped

    def add_vehicle(self, t_sent_s: float, t_arrival_s: float, rpy_rad: Vec3, body_rates_rad_s: Vec3) -> None:
        """One ATTITUDE: (roll, pitch, yaw) and body rates (p, q, r)."""
        if not all(math.isfinite(v) for v in (t_sent_s, *rpy_rad)):
            return
        rates = euler_rates_from_body(rpy_rad[0], rpy_rad[1], *body_rates_rad_s)
        t = self._time("vehicle", t_sent_s, t_arrival_s)
        self.vehicle.add(AttitudeSample(t, euler_to_quat(*rpy_rad), rates, True))

    def add_gimbal(
        self, t_sent_s: float, t_arrival_s: float, q_wxyz: Quat, rates_rad_s: Vec3, yaw_in_earth_frame: bool
    ) -> None:
        """One GIMBAL_DEVICE_ATTITUDE_STATUS: its quaternion, angular velocity (NaN: unknown), yaw frame."""
        if not all(math.isfinite(v) for v in (t_sent_s, *q_wxyz)) or not any(q_wxyz):
            return
        t = self._time("gimbal", t_sent_s, t_arrival_s)
        self.gimbal.add(AttitudeSample(t, tuple(q_wxyz), tuple(rates_rad_s), yaw_in_earth_frame))  # type: ignore[arg-type]

    def add_position(self, t_sent_s: float, t_arrival_s: float, ned_m: Vec3, vel_ned_m_s: Vec3) -> None:
        """One LOCAL_POSITION_NED."""
        if not all(math.isfinite(v) for v in (t_sent_s, *ned_m)):
            return
        t = self._time("position", t_sent_s, t_arrival_s)
        self.position.add(PositionSample(t, tuple(ned_m), tuple(vel_ned_m_s)))  # type: ignore[arg-type]

    def _count(self, how: str, count: bool) -> None:
        if count:
            self.counts[how] += 1

    def header_for(
        self, frame_index: int, t_capture_s: float, intrinsics: CameraIntrinsics, *, count: bool = True
    ) -> FrameHeader | None:
        """A frame header with the attitude and position at ``t_capture_s`` (None: no vehicle
        attitude recent enough); the gimbal angles relative to the body, as the simulator writes
        them. ``count``: add how it was found to :attr:`counts` (a frame's first look-up)."""
        v = self.vehicle.at(t_capture_s)
        if v is None:
            self._count("missing", count)
            return None
        vr, vp, vy = (math.degrees(a) for a in quat_to_euler(v[0]))
        how: str = v[2]
        if len(self.gimbal) == 0:  # no gimbal device: the camera is fixed to the body
            groll, gpitch, gyaw = 0.0, 0.0, 0.0
        else:
            g = self.gimbal.at(t_capture_s)
            if g is None:
                self._count("missing", count)
                return None
            er, ep, ey = (math.degrees(a) for a in quat_to_euler(g[0]))
            yaw_rel = _wrap_deg(ey - vy) if g[1] else ey
            # the device's roll and pitch are against the horizon: relative to the body, as headers have them
            groll, gpitch, gyaw = er - vr, ep - vp, yaw_rel
            how = max(how, g[2], key=_HOW_RANK.index)  # the worse of the two
        pos = self.position.at(t_capture_s)
        ned = pos[0] if pos is not None else (math.nan, math.nan, math.nan)
        self._count(how, count)
        return FrameHeader.at_pose(
            frame_index,
            round(t_capture_s * 1e9),
            FrameEncoding.BGR8,
            intrinsics,
            gimbal_rpy_deg=(groll, gpitch, gyaw),
            vehicle_rpy_deg=(vr, vp, vy),
            vehicle_ned_m=(ned[0], ned[1], ned[2]),
        )
