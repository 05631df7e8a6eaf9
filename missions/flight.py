"""The ground station's state machine: connect, arm, take off, acquire, follow, land.

One :meth:`Flight.step` per lockstep tick (or per loop pass in real time); each :class:`Phase` has
one handler. Commands to the autopilot wait for their COMMAND_ACK; camera commands are queued and
sent again after a temporary rejection (e.g. no video frame yet), up to :data:`CAMERA_RETRIES` tries.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from companion.mavlink_ids import COMPONENT_CAMERA, MAV_RESULT_TEMPORARILY_REJECTED
from missions import gcs as g
from missions.gcs import MissionError
from missions.landing import LandingWatch
from missions.launch import RunnerOptions
from missions.procs import Supervisor
from missions.spec import MissionSpec
from pvtpp.clock import Clock
from pvtpp.types import Box

__all__ = ["CAMERA_RETRIES", "Flight", "FlightState", "FollowProgress", "Phase"]

log = logging.getLogger(__name__)

#: sends of one camera command after temporary rejections, the first included
CAMERA_RETRIES = 5


class Phase(enum.Enum):
    """The mission's phases, in flight order; the value is the name in summaries and logs."""

    START = "start"
    CONNECT = "connect"
    ARM = "arm"
    TAKEOFF = "takeoff"
    ACQUIRE = "acquire"
    ACQUIRING = "acquiring"  # the camera commands are queued or waiting for their ACK
    FOLLOW = "follow"
    LAND = "land"
    LANDED = "landed"


class FollowProgress:
    """How far a run's follow phase is, in simulated seconds: a line every ``every_s`` (default: 5 s,
    or half the phase when it is shorter; mission compare / sweep fly many runs at once, the label
    tells them apart)."""

    def __init__(self, label: str, start_s: float, duration_s: float, every_s: float | None = None) -> None:
        self.label, self.start_s, self.duration_s = label, start_s, duration_s
        self.every_s = every_s if every_s is not None else min(5.0, max(duration_s, 1e-3) / 2)
        self._next_s = self.every_s

    def update(self, t_s: float) -> str | None:
        """The line to log when ``t_s`` has passed the next mark (at most one per call), else None."""
        done = min(t_s - self.start_s, self.duration_s)
        if done < self._next_s or self._next_s > self.duration_s:
            return None
        while self._next_s <= done:
            self._next_s += self.every_s
        return f"{self.label}: follow {done:.1f} / {self.duration_s:g} s simulated ({100 * done / self.duration_s:.0f} %)"


@dataclass
class FlightState:
    phase: Phase = Phase.START
    acquisition_frame: int | None = None
    acquisition_box: Box | None = None
    acquisition_t_s: float | None = None
    follow_end_t_s: float | None = None
    last_frame: int | None = None
    landed: bool | None = None
    landing_note: str | None = None  # why the mission did not wait for touchdown (one line)
    airborne_start: bool = False
    sync_fallbacks: int = 0  # lockstep camera commands sent without the companion's heartbeat
    phase_times: list[tuple[Phase, float]] = field(default_factory=list)

    def enter(self, phase: Phase, t_s: float) -> None:
        log.info("phase %s at sim t=%.3f s", phase.value, t_s)
        self.phase = phase
        self.phase_times.append((phase, t_s))

    @property
    def phase_entered_t_s(self) -> float:
        return self.phase_times[-1][1]


@dataclass(frozen=True)
class _CameraCommand:
    """A queued camera command: ``send()`` puts it on the wire and returns the ACK search start
    (None: cannot go out yet); ``tries`` counts the sends after temporary rejections."""

    what: str
    send: Callable[[], int | None]
    command: int
    allow_fail: bool = False
    tries: int = 1


@dataclass
class _AckWait:
    what: str
    command: int
    comp: int
    since: int
    tick: int | None  # lockstep: the tick it was sent at
    t_wall_s: float
    allow_fail: bool = False
    # camera commands: what to queue again after a TEMPORARILY_REJECTED (e.g. no video frame yet)
    resend: _CameraCommand | None = None


def _altitude(truth) -> float | None:
    if truth is None or truth.vehicle_ned_m is None:
        return None
    return -truth.vehicle_ned_m[2]


def _acquisition_box(truth) -> Box | None:
    if truth is None or not truth.in_view or truth.box is None or truth.image_wh_px is None:
        return None
    b = truth.box.clipped(*truth.image_wh_px)
    return b if b.w_px >= 2.0 and b.h_px >= 2.0 else None


class Flight:
    """The GCS's state machine: one :meth:`step` per lockstep tick (or per loop pass in real time).

    In lockstep every decision depends only on what the simulator sent for ticks up to the current
    one, so two runs make the same decisions at the same ticks:

    * commands to the autopilot are sent while the simulator waits for this runner's ``done`` and
      are applied by it at the next tick;
    * commands to the camera are sent at whole simulated seconds, after the companion's camera
      heartbeat of that tick arrived (it is sent at the end of the companion's step), so the
      companion handles them at the next tick;
    * an ACK is looked at two ticks after its command, when it has certainly arrived.
    """

    def __init__(self, spec: MissionSpec, gcs, recorder, sup: Supervisor, clock: Clock, opts: RunnerOptions):
        self.spec = spec
        self.gcs = gcs
        self.rec = recorder
        self.sup = sup
        self.clock = clock
        self.opts = opts
        self.lockstep = spec.clock == "lockstep"
        self.state = FlightState()
        self._t0_wall = clock.now_s()
        self._acks: list[_AckWait] = []
        self._camera_queue: list[_CameraCommand] = []
        self._landing: LandingWatch | None = None
        self._progress: FollowProgress | None = None
        self.tick_index: int | None = None
        self.t_s = -math.inf
        self._t_ns: int | None = None
        self._handlers: dict[Phase, Callable[[object, float], bool]] = {
            Phase.START: self._start,
            Phase.CONNECT: self._connect,
            Phase.ARM: self._arm,
            Phase.TAKEOFF: self._takeoff,
            Phase.ACQUIRE: self._acquire,
            Phase.ACQUIRING: self._acquiring,
            Phase.FOLLOW: self._follow,
            Phase.LAND: self._land,
            Phase.LANDED: self._landed,
        }

    def _wall(self) -> float:
        return self.clock.now_s()

    # ----- acknowledgements -----------------------------------------------------------------------
    def _expect_ack(self, what: str, command: int, comp: int, since: int, allow_fail: bool = False) -> None:
        self._acks.append(_AckWait(what, command, comp, since, self.tick_index, self._wall(), allow_fail))

    def _check_acks(self) -> None:
        """Raise for a refused command; in lockstep a missing ACK two ticks later is an error too."""
        keep = []
        for w in self._acks:
            early = self.lockstep and w.tick is not None and self.tick_index is not None
            if early and self.tick_index < w.tick + 2:
                keep.append(w)
                continue
            ack = self.gcs.ack_for(w.command, w.comp, w.since)
            if ack is None:
                if self._wall() - w.t_wall_s > self.opts.ack_timeout_s:
                    raise MissionError(f"{w.what}: no COMMAND_ACK within {self.opts.ack_timeout_s:.0f} s")
                keep.append(w)
                continue
            retry = ack.result == MAV_RESULT_TEMPORARILY_REJECTED and w.resend is not None
            if retry and w.resend.tries < CAMERA_RETRIES:
                texts = "; ".join(self.gcs.state.statustexts[-1:])
                log.warning(
                    "%s temporarily rejected (try %d of %d), sending again: %s",
                    w.what,
                    w.resend.tries,
                    CAMERA_RETRIES,
                    texts,
                )
                self._camera_queue.insert(0, dataclasses.replace(w.resend, tries=w.resend.tries + 1))
                continue
            if not ack.accepted and not w.allow_fail:
                texts = "; ".join(self.gcs.state.statustexts[-3:])
                raise MissionError(f"{w.what} refused (MAV_RESULT {ack.result}). {texts}")
        self._acks = keep

    def _acked(self, command: int) -> bool:
        return not any(w.command == command for w in self._acks)

    # ----- camera commands -----------------------------------------------------------------------------
    def _camera(
        self, what: str, send: Callable[[], int | None], command: int, allow_fail: bool = False
    ) -> None:
        self._camera_queue.append(_CameraCommand(what, send, command, allow_fail))

    def camera_sync_due(self, t_ns: int) -> bool:
        """Lockstep: camera commands go out at whole simulated seconds (see the class docstring)."""
        return bool(self._camera_queue) and t_ns % 1_000_000_000 == 0 and t_ns > 0

    def flush_camera(self) -> None:
        """Send the queued camera commands in order; one that cannot go out yet stops the flush."""

        while self._camera_queue:
            cmd = self._camera_queue[0]
            since = cmd.send()
            if since is None:
                return
            self._camera_queue.pop(0)
            self._expect_ack(cmd.what, cmd.command, COMPONENT_CAMERA, since, cmd.allow_fail)
            self._acks[-1].resend = cmd

    def _send_track_rectangle(self) -> int | None:
        """TRACK_RECTANGLE with the newest in-view ground-truth box (None: not in view now, retry)."""
        truth = self._truth()
        b = _acquisition_box(truth)
        if b is None:
            return None
        w, h = truth.image_wh_px
        x1, y1, x2, y2 = b.to_corners()
        since = self.gcs.track_rectangle(x1 / w, y1 / h, x2 / w, y2 / h)
        st = self.state
        st.acquisition_frame = truth.frame_index
        st.acquisition_box = b
        st.acquisition_t_s = truth.t_s
        log.info("TRACK_RECTANGLE sent for frame %d: %s", truth.frame_index, b.to_xywh())
        return since

    # ----- the state machine ---------------------------------------------------------------------------
    def _truth(self):
        """The newest frame the decisions may use (lockstep: exposed by the current tick)."""
        if self._t_ns is not None:
            return self.rec.truth_at(self._t_ns)
        return self.rec.snapshot()[0]

    def step(self, t_s: float, tick_index: int | None = None, t_ns: int | None = None) -> bool:
        """Advance the mission at simulated time ``t_s``; False when it is over."""
        self.tick_index = tick_index
        self.t_s = t_s
        self._t_ns = t_ns
        self.sup.check()
        self._check_acks()
        truth = self._truth()
        if truth is not None:
            self.state.last_frame = truth.frame_index
        return self._handlers[self.state.phase](truth, t_s)

    # one handler per phase: (the newest ground truth, sim time) -> the mission goes on
    def _start(self, truth, t_s: float) -> bool:
        self.state.enter(Phase.CONNECT, t_s)
        return self._connect(truth, t_s)

    def _connect(self, truth, t_s: float) -> bool:
        st = self.state
        cam_ok = self.gcs.have_camera() and (not self.lockstep or (self.tick_index or 0) >= 1)
        if self.gcs.have_autopilot() and cam_ok and truth is not None and truth.vehicle_ned_m is not None:
            alt = -truth.vehicle_ned_m[2]
            if alt >= self.spec.control.altitude_m - 1.5 or alt > 2.0:
                # the scenario starts in the air: nothing to arm or take off (autopilots refuse
                # to arm in flight); the companion holds its own altitude band from here
                st.airborne_start = True
                st.enter(Phase.ACQUIRE, t_s)
            else:
                since = self.gcs.arm()
                self._expect_ack("arm", g.MAV_CMD_COMPONENT_ARM_DISARM, g.AUTOPILOT_COMPID, since)
                st.enter(Phase.ARM, t_s)
        elif self._wall() - self._t0_wall > self.opts.connect_timeout_s:
            missing = [
                n
                for n, ok in (
                    ("autopilot heartbeat", self.gcs.have_autopilot()),
                    ("camera heartbeat", self.gcs.have_camera()),
                    ("ground truth on zenoh", truth is not None),
                )
                if not ok
            ]
            raise MissionError(f"connect: no {', '.join(missing)} within {self.opts.connect_timeout_s:.0f} s")
        return True

    def _arm(self, truth, t_s: float) -> bool:
        if self._acked(g.MAV_CMD_COMPONENT_ARM_DISARM):
            since = self.gcs.takeoff(self.spec.control.altitude_m)
            self._expect_ack("takeoff", g.MAV_CMD_NAV_TAKEOFF, g.AUTOPILOT_COMPID, since)
            self.state.enter(Phase.TAKEOFF, t_s)
        return True

    def _takeoff(self, truth, t_s: float) -> bool:
        alt = _altitude(truth)
        if alt is not None and alt >= self.spec.control.altitude_m - 1.5:
            self.state.enter(Phase.ACQUIRE, t_s)
        elif t_s - self.state.phase_entered_t_s > self.opts.takeoff_timeout_sim_s:
            raise MissionError(
                f"takeoff: altitude {alt} m after {self.opts.takeoff_timeout_sim_s:.0f} s "
                f"(wanted {self.spec.control.altitude_m} m)"
            )
        return True

    def _acquire(self, truth, t_s: float) -> bool:
        if t_s - self.state.phase_entered_t_s > self.opts.acquire_timeout_sim_s:
            raise MissionError(
                f"acquire: the target was not in view for {self.opts.acquire_timeout_sim_s:.0f} s"
            )
        if _acquisition_box(truth) is not None:
            # the box is taken from the newest ground truth when the command actually goes out
            self._camera(
                "tracking-status interval", self.gcs.request_tracking_status, g.MAV_CMD_SET_MESSAGE_INTERVAL
            )
            self._camera("TRACK_RECTANGLE", self._send_track_rectangle, g.MAV_CMD_CAMERA_TRACK_RECTANGLE)
            self.state.enter(Phase.ACQUIRING, t_s)
        return True

    def _acquiring(self, truth, t_s: float) -> bool:
        st = self.state
        if (
            st.acquisition_t_s is not None
            and not self._camera_queue
            and self._acked(g.MAV_CMD_CAMERA_TRACK_RECTANGLE)
        ):
            # sent and accepted (a temporary rejection sends it again with a newer box): the
            # follow phase starts with the frame whose box was sent
            st.follow_end_t_s = st.acquisition_t_s + self.spec.duration_s
            st.enter(Phase.FOLLOW, t_s)
        return True

    def _follow(self, truth, t_s: float) -> bool:
        assert self.state.follow_end_t_s is not None
        if self._progress is None:
            self._progress = FollowProgress(
                f"{self.spec.name} {self.spec.predictor.name}@{self.spec.latency_spec.label}",
                self.state.follow_end_t_s - self.spec.duration_s,
                self.spec.duration_s,
            )
        if truth is not None:
            line = self._progress.update(truth.t_s)
            if line is not None:
                log.info("%s", line)
        if truth is not None and truth.t_s >= self.state.follow_end_t_s:
            self._camera("STOP_TRACKING", self.gcs.stop_tracking, g.MAV_CMD_CAMERA_STOP_TRACKING)
            since = self.gcs.land()
            self._expect_ack("land", g.MAV_CMD_NAV_LAND, g.AUTOPILOT_COMPID, since, allow_fail=True)
            self.state.enter(Phase.LAND, t_s)
        return True

    def _land(self, truth, t_s: float) -> bool:
        st = self.state
        if not self.opts.wait_landed or st.landing_note is not None:
            st.landed = None if not self.opts.wait_landed else False
            return bool(self._camera_queue)  # stop tracking still to go out
        if self._landing is None:
            self._landing = LandingWatch(
                start_t_s=st.phase_entered_t_s, budget_s=self.opts.land_timeout_sim_s
            )
        # the autopilot's own position first: the simulator's camera (and so the ground truth) may
        # pause in the descent (RunnerOptions.camera_while_landing)
        ned = self.gcs.state.local_position_ned_m
        alt = -ned[2] if ned is not None else _altitude(truth)
        verdict = self._landing.update(t_s, alt, self.gcs.state.landed_state)
        if verdict.landed:
            st.landed = True
            st.enter(Phase.LANDED, t_s)
            return False
        if verdict.done:
            log.warning("%s", verdict.note)
            st.landed = False
            st.landing_note = verdict.note
            return bool(self._camera_queue)  # stop tracking still to go out
        return True

    def _landed(self, truth, t_s: float) -> bool:
        return False  # the mission is over
