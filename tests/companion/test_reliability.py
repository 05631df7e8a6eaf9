"""Issue 15 (reliability): frames that stop, a camera that fails, a link that goes quiet, a log
killed in a stall. Real pymavlink endpoints on loopback, stepped on a virtual clock."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from pymavlink import mavutil

from companion.app import run_realtime
from companion.flight_records import logged_commands
from companion.safety import SafetyConfig, Supervisor, TrackState
from companion.sources.base import SourceError
from companion.sources.recovery import SourceRecovery
from pvtpp.records.flightlog import read_flight_log
from pvtpp.types import Box
from tests.companion.doubles import H, SyntheticCamera, W, drain, settle
from tests.companion.harness import make_rig

m = mavutil.mavlink


def start_tracking(rig):
    rig.step(n=3)
    assert rig.companion.request_track(rig.camera_src.true_box(rig.clock.now_s()), rig.clock.now_s())


def setpoints(rig, t0=-1.0, t1=1e9):
    return [(t, sp) for t, sp in rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED") if t0 <= t < t1]


def moving(sp) -> bool:
    return any(abs(v) > 1e-9 for v in (sp.vx, sp.vy, sp.vz, sp.yaw_rate))


def texts(rig) -> list[str]:
    return [msg.text for _, msg in rig.gcs_of_type("STATUSTEXT")]


def pump_until_quiet(rig) -> None:
    """Collect what is still on the way (wall time only for loopback delivery)."""
    for _ in range(20):
        settle(0.01)
        rig.autopilot.pump(rig.clock.now_s())


class SlowCamera(SyntheticCamera):
    """The synthetic target, crawling at 3 px/s: still in view (and near its last box) after 8 s."""

    @staticmethod
    def centre(t_s: float) -> tuple[float, float]:
        return 100.0 + 3.0 * t_s, 120.0

    def image_at(self, t_s):
        img = np.full((H, W, 3), 20, np.uint8)
        cx, cy = self.centre(t_s)
        s = self.size // 2
        img[round(cy) - s : round(cy) + s, round(cx) - s : round(cx) + s] = 230
        return img

    def true_box(self, t_s):
        cx, cy = self.centre(t_s)
        return Box.from_center((round(cx), round(cy), self.size, self.size))


def slow_rig(vehicle_port: int, gcs_port: int, **kw):
    rig = make_rig(vehicle_port, gcs_port, **kw)
    rig.companion.source = rig.camera_src = SlowCamera(rig.clock)
    return rig


# ----- finding 3: frames stop while MAVLink is alive ---------------------------------------------------
def test_frames_stopped_for_8_s_coast_then_hold_then_reacquire():
    with slow_rig(14801, 14802) as rig:
        sup = rig.companion.supervisor
        coast_s = rig.companion.config.safety.coast_s
        start_tracking(rig)
        rig.step(n=150)
        assert sup.state == TrackState.ACTIVE and any(moving(sp) for _, sp in setpoints(rig, 1.0))
        rig.camera_src.paused = True
        t_pause = rig.clock.now_s()
        t_coast = t_hold = None
        for _ in range(800):  # 8 s without a frame
            rig.step()
            if t_coast is None and sup.state == TrackState.COASTING:
                t_coast = rig.clock.now_s()
            if t_hold is None and sup.state == TrackState.LOST:
                t_hold = rig.clock.now_s()
        assert t_coast is not None and t_coast - t_pause <= 0.5, t_coast
        assert t_hold is not None and t_hold - t_pause <= coast_s + 0.05, t_hold
        after = setpoints(rig, t_hold + 0.011)
        assert len(after) >= 100, "the hold is not streamed"
        assert not any(moving(sp) for _, sp in after), "a non-zero setpoint after the hold"
        said = texts(rig)
        assert any("video stalled: coasting" in t for t in said), said
        assert any("video lost: holding" in t for t in said), said
        # frames come back: the companion says so and tracks again (re-initialised on the last box)
        rig.camera_src.paused = False
        t_back = rig.clock.now_s()
        rig.step(n=100)
        assert any("video back: re-acquiring" in t for t in texts(rig)), texts(rig)
        assert rig.companion.stats.reacquisitions == 1
        assert sup.state == TrackState.ACTIVE
        assert next(c.why for c in sup.changes if c.t_s >= t_back) == "frames back: re-acquiring"
        assert any(moving(sp) for _, sp in setpoints(rig, t_back))


def test_a_short_stall_coasts_and_goes_on_without_holding():
    with make_rig(14803, 14804) as rig:
        sup = rig.companion.supervisor
        start_tracking(rig)
        rig.step(n=100)
        rig.camera_src.paused = True
        rig.step(n=60)  # 0.6 s: past the frame timeout, within coast_s
        assert sup.state == TrackState.COASTING and sup.blind
        rig.camera_src.paused = False
        rig.step(n=30)
        assert sup.state == TrackState.ACTIVE
        assert "video back: tracking" in texts(rig)
        assert rig.companion.stats.reacquisitions == 0


def test_supervisor_frame_watchdog_on_its_own():
    s = Supervisor(coast_s=2.0, frame_timeout_s=0.3)
    s.frame_arrived(0.0)
    s.start(0.0)
    assert s.update(0.3) is None
    ch = s.update(0.31)
    assert ch is not None and ch.new == TrackState.COASTING and s.blind
    assert s.observe(0.35, True) is None and s.state == TrackState.COASTING  # an old frame's result
    ch = s.update(2.36)
    assert ch is not None and ch.new == TrackState.LOST and s.lost_blind
    assert s.frame_arrived(3.0) and s.lost_blind  # the owner re-acquires and calls start
    s.start(3.0, "frames back")
    assert not s.lost_blind and s.state == TrackState.ACTIVE


@pytest.mark.parametrize(
    "key, value",
    [
        ("frame_timeout_s", 0.0),
        ("frame_timeout_s", float("inf")),
        ("source_retry_s", -1.0),
        ("source_retry_max_s", 0.1),
        ("source_retry_attempts", 0),
    ],
)
def test_safety_watchdog_settings_are_checked(key, value):
    with pytest.raises(ValueError, match=key):
        SafetyConfig(**{key: value})


# ----- finding 4: a camera that fails ---------------------------------------------------------------
class FlakyCamera(SlowCamera):
    """Fails (a read error) at ``fail_at_s``; the first ``bad_reopens`` reopenings fail too."""

    reopenable = True

    def __init__(self, clock, fail_at_s: float, bad_reopens: int = 0, reopenable: bool = True):
        super().__init__(clock)
        self.fail_at_s, self.bad_reopens = fail_at_s, bad_reopens
        self.reopenable = reopenable
        self.reopen_times: list[float] = []
        self._failed: str | None = None

    def _poll_raw(self):
        if self._failed is None and self.clock.now_s() >= self.fail_at_s:
            self._failed = "read failed"
        if self._failed is not None:
            self.paused = True
        return super()._poll_raw()

    @property
    def failure(self):
        return self._failed

    def reopen(self):
        self.reopen_times.append(self.clock.now_s())
        if len(self.reopen_times) <= self.bad_reopens:
            raise SourceError("device not there")
        self._failed, self.paused, self.fail_at_s = None, False, float("inf")


def test_a_camera_that_fails_is_held_for_reported_and_reopened_with_back_off():
    with slow_rig(14805, 14806) as rig:
        cam = FlakyCamera(rig.clock, fail_at_s=1.5, bad_reopens=2)
        rig.companion.source = rig.camera_src = cam
        start_tracking(rig)
        rig.step(n=600)  # fails at 1.5 s; reopenings at 2.0 (fails), 3.0 (fails), 5.0 s
        assert [round(t, 2) for t in cam.reopen_times] == [2.0, 3.0, 5.0]
        said = texts(rig)
        assert any("camera failed, retrying" in t for t in said), said
        assert "camera reopened" in said
        assert rig.companion.stats.source_failures == 1
        # down from 1.5 to 5.0 s: held (zero velocity) before it came back, tracking after
        assert not any(moving(sp) for _, sp in setpoints(rig, 1.5 + 2.1, 5.0))
        assert rig.companion.stats.reacquisitions == 1
        assert any(moving(sp) for _, sp in setpoints(rig, 5.1))


def _self_paced(rig) -> None:
    """run_realtime's waits advance the rig's virtual clock (no wall time)."""

    def wait_until(t_s, timeout_s=None):
        rig.clock.set_s(max(t_s, rig.clock.now_s()))
        return True

    rig.clock.wait_until = wait_until


def test_a_camera_that_cannot_come_back_holds_and_exits_with_a_failure_code():
    with make_rig(14807, 14808) as rig:
        start_tracking(rig)
        rig.step(n=100)
        assert moving(setpoints(rig)[-1][1])
        rig.companion.source = FlakyCamera(rig.clock, fail_at_s=0.0, reopenable=False)
        _self_paced(rig)
        code = run_realtime(rig.companion, threading.Event(), duration_s=5.0)
        assert code == 1
        pump_until_quiet(rig)
        last = setpoints(rig)[-1][1]
        assert not moving(last), "no hold before the exit"
        rig.gcs_msgs.extend((rig.clock.now_s(), msg) for msg in drain(rig.gcs))
        assert any("camera lost: holding" in t for t in texts(rig)), texts(rig)


def test_a_file_that_ends_holds_and_exits_0():
    with make_rig(14809, 14810) as rig:
        start_tracking(rig)
        rig.step(n=100)
        rig.camera_src.exhausted = lambda: True
        _self_paced(rig)
        assert run_realtime(rig.companion, threading.Event()) == 0
        pump_until_quiet(rig)
        assert not moving(setpoints(rig)[-1][1])


def test_source_recovery_back_off_is_bounded_and_clocked():
    cam = FlakyCamera(None, fail_at_s=0.0, bad_reopens=100)
    cam.clock = type("C", (), {"now_s": lambda self: t[0]})()
    t = [0.0]
    rec = SourceRecovery(retry_s=0.5, retry_max_s=2.0, attempts=5)
    kinds = []
    while rec.fatal is None and t[0] < 60:
        _, ev = rec.poll(cam, t[0])
        kinds += [e.kind for e in ev]
        t[0] = round(t[0] + 0.1, 6)
    assert [round(x, 2) for x in cam.reopen_times] == [0.5, 1.5, 3.5, 5.5, 7.5]  # 1, 2, 2 s: capped
    assert kinds == ["failed", "retry_failed", "fatal"]
    assert "5 reopenings" in rec.fatal


def test_a_poll_that_raises_is_a_failure_not_a_crash():
    class Raising(SyntheticCamera):
        def _poll_raw(self):
            raise SourceError("replay: video ends before logged frame 7")

    rec = SourceRecovery()
    frames, ev = rec.poll(Raising(None), 1.0)
    assert frames == [] and [e.kind for e in ev] == ["fatal"] and "video ends" in rec.fatal


# ----- finding 5: the autopilot's heartbeat stops ---------------------------------------------------------
def test_link_loss_one_hold_within_one_control_period_then_silence_then_resume_from_rest():
    with make_rig(14811, 14812) as rig:
        cfg = rig.companion.config
        period = 1.0 / cfg.control.rate_hz
        start_tracking(rig)
        rig.step(n=150)
        rig.autopilot.heartbeats_on = False
        t_last_hb = rig.companion.vehicle.state.t_last_heartbeat_s
        rig.step(n=500)
        t_lost = t_last_hb + cfg.safety.heartbeat_timeout_s
        late = setpoints(rig, t_lost + period)
        assert len(late) == 0, f"{len(late)} setpoints more than one control period after the timeout"
        last_t, last = setpoints(rig)[-1]
        assert t_lost < last_t <= t_lost + period and not moving(last), "no hold when the link was lost"
        assert rig.companion.stats.link_loss_holds == 1
        # back: commanding resumes from rest (the acceleration limit ramps up from the hold)
        rig.autopilot.heartbeats_on = True
        t_on = rig.clock.now_s()
        rig.step(n=100)
        resumed = setpoints(rig, t_on)
        assert len(resumed) > 5
        first = resumed[0][1]
        assert (
            first.vx**2 + first.vy**2 + first.vz**2
        ) ** 0.5 <= cfg.safety.limits.max_accel_m_s2 * period + 1e-6


# ----- finding 6: commands are written when sent ---------------------------------------------------------
def test_commands_are_logged_as_sent_during_a_frame_stall(tmp_path):
    path = tmp_path / "flight.jsonl"
    with make_rig(14813, 14814, log_path=path) as rig:
        start_tracking(rig)
        rig.step(n=100)
        rig.camera_src.paused = True
        rig.step(n=400)  # a 4 s stall: no frame, no frame record
        now = rig.clock.now_s()
        flight = read_flight_log(path)  # read while the companion runs, as after a kill
        cmds = logged_commands(flight)
        assert cmds and now - cmds[-1].t_s <= 0.5, f"the log ends {now - cmds[-1].t_s:.2f} s before now"
        assert len(cmds) == rig.companion.stats.velocity_sent + rig.companion.stats.gimbal_sent
        lines = path.read_text().splitlines()
        cmd_lines = [ln for ln in lines if '"type":"command"' in ln]
        assert len(cmd_lines) == len(cmds) and max(len(ln) for ln in cmd_lines) < 200


def test_the_frame_timeout_must_cover_two_frame_periods():
    from companion.config import CompanionConfig
    from pvtpp.config import ConfigError, load_config

    with pytest.raises(ConfigError, match=r"frame_timeout_s \(0.3 s\) must cover at least two frame periods"):
        load_config(CompanionConfig, None, ["tracking.fps=5"])
    cfg = load_config(CompanionConfig, None, ["tracking.fps=5", "safety.frame_timeout_s=0.5"])
    assert cfg.safety.frame_timeout_s == 0.5
