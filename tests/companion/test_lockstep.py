"""Lockstep: a scripted simulator (real zenoh sessions + a pymavlink autopilot) drives the companion.

The sim side follows the protocol exactly: frames + ground truth for (t_prev, t], then the tick
with the count of MAVLink messages it sent; it waits for the companion's done and for the number
of MAVLink messages the done announces. Two runs must give byte-identical flight logs.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import pytest

from companion.app import Companion, CompanionConfig
from companion.groundtruth import GroundTruthFeed
from companion.lockstep import LockstepDriver
from companion.pipeline import TrackingPipeline, resolve_latency
from companion.sources.zenoh_stream import ZenohFrameSource
from companion.vehicle.base import LinkError, VehicleLink
from companion.vehicle.mavlink import MavlinkVehicleLink
from companion.wire import (
    LOCKSTEP_READY_TICK,
    CameraIntrinsics,
    FrameEncoding,
    FrameHeader,
    GroundTruth,
    LockstepDone,
    LockstepTick,
    Visibility,
    encode_frame,
    keys,
    zenoh_config,
)
from pvtpp.clock import VirtualClock
from pvtpp.records.flightlog import FlightLogWriter, read_flight_log
from tests.companion.doubles import (
    BlobTracker,
    ConstantVelocityPredictor,
    FakeAutopilot,
    H,
    SyntheticCamera,
    W,
)

TICK_NS = 20_000_000  # 50 Hz control ticks
FRAME_NS = 1_000_000_000 // 30


def fly(log_path, zport: int, mport: int, n_ticks: int = 100) -> tuple[list[LockstepDone], FakeAutopilot]:
    import zenoh

    k = keys()
    sim = zenoh.open(zenoh_config(listen=[f"tcp/127.0.0.1:{zport}"]))
    comp_session = zenoh.open(zenoh_config(connect=[f"tcp/127.0.0.1:{zport}"]))
    clock = VirtualClock()
    src = ZenohFrameSource(f"zenoh://127.0.0.1:{zport}", clock, stamp="sender", session=comp_session)
    gt = GroundTruthFeed(comp_session)
    cfg = CompanionConfig()
    cfg.tracking.init_from_ground_truth = True
    pipe = TrackingPipeline(
        BlobTracker(), ConstantVelocityPredictor(), clock, latency=resolve_latency("xavier-siamrpn-mobile", 7)
    )
    vehicle = MavlinkVehicleLink(f"udpin:127.0.0.1:{mport}")
    writer = FlightLogWriter(log_path, {"test": "lockstep"})
    comp = Companion(cfg, clock, src, pipe, vehicle, None, writer, gt)
    driver = LockstepDriver(comp, comp_session, clock, timeout_s=10.0)
    ap = FakeAutopilot(mport)
    dones: list[LockstepDone] = []
    readies: list[int] = []  # len(dones) when each ready came: the companion says it before tick 0's done
    done_cv = threading.Condition()

    def on_done(sample):
        with done_cv:
            done = LockstepDone.unpack(sample.payload.to_bytes())
            if done.tick_index == LOCKSTEP_READY_TICK:  # a ready is no tick's done
                readies.append(len(dones))
            else:
                dones.append(done)
            done_cv.notify_all()

    sub = sim.declare_subscriber(k.done("companion"), on_done)
    # as the simulator declares them in lockstep: a full queue blocks, it never drops a frame the
    # tick then counts (zenoh's default for put is to drop under congestion)
    block = zenoh.CongestionControl.BLOCK
    frames_pub = sim.declare_publisher(k.frames, congestion_control=block)
    gt_pub = sim.declare_publisher(k.ground_truth, congestion_control=block)
    tick_pub = sim.declare_publisher(k.tick, congestion_control=block)
    deadline = time.monotonic() + 10
    while not tick_pub.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.02)
    cam = SyntheticCamera(VirtualClock())
    errors: list[BaseException] = []

    def run():
        try:
            driver.run(max_ticks=n_ticks)
        except BaseException as exc:
            errors.append(exc)

    th = threading.Thread(target=run)
    th.start()
    try:
        with done_cv:  # as the simulator does: tick 0 only once the participant said it is ready
            assert done_cv.wait_for(lambda: bool(readies), timeout=120), "the companion never said ready"
        next_frame = 0
        received_from_companion = 0
        for i in range(n_ticks):
            t_ns = (i + 1) * TICK_NS
            n_frames = 0
            while next_frame * FRAME_NS <= t_ns:
                t_cap = next_frame * FRAME_NS
                hdr = FrameHeader.at_pose(
                    next_frame,
                    t_cap,
                    FrameEncoding.BGR8,
                    CameraIntrinsics(W, H, 160.0, 160.0, W / 2, H / 2),
                    gimbal_rpy_deg=(0, -30.0, 0),
                    vehicle_rpy_deg=(0, 0, 0),
                    vehicle_ned_m=(0, 0, -20.0),
                )
                frames_pub.put(encode_frame(hdr, cam.image_at(t_cap / 1e9)))
                b = cam.true_box(t_cap / 1e9)
                gt_pub.put(
                    GroundTruth(
                        next_frame,
                        t_cap,
                        b.x_px,
                        b.y_px,
                        b.w_px,
                        b.h_px,
                        Visibility.IN_VIEW,
                        1.0,
                        0,
                        0,
                        0,
                        2.0,
                    ).pack()
                )
                next_frame += 1
                n_frames += 1
            n_mav = 0
            if i % 25 == 0:
                ap.heartbeat()
                ap.telemetry()
                n_mav = 3
            tick_pub.put(LockstepTick(i, t_ns, n_frames, n_mav).pack())
            with done_cv:
                # the first done waits for the companion's start-up (imports, weights): minutes on a
                # loaded machine; later ones are one step each
                bound_s = 120 if i == 0 else 10
                assert done_cv.wait_for(lambda i=i: len(dones) > i, timeout=bound_s), f"no done for tick {i}"
            want = received_from_companion + dones[i].n_mavlink
            t_wait = time.monotonic() + 5
            while len(ap.received) < want and time.monotonic() < t_wait:
                ap.pump(t_ns / 1e9)
                time.sleep(0.0005)
            assert len(ap.received) == want, f"tick {i}: done says {dones[i].n_mavlink} messages"
            received_from_companion = want
    finally:
        th.join(timeout=20)
        sub.undeclare()
        driver.close()
        comp.close()
        sim.close()
        comp_session.close()
        ap.close()
    assert not errors, errors
    assert readies == [0]
    return dones, ap


@pytest.mark.parametrize("ports", [(17621, 14751)])
def test_lockstep_protocol_and_bit_for_bit_logs(tmp_path, ports):
    a, b = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    dones_a, ap_a = fly(a, *ports)
    dones_b, _ = fly(b, ports[0] + 1, ports[1] + 1)
    assert [d.tick_index for d in dones_a] == list(range(100))
    assert sum(d.n_mavlink for d in dones_a) == len(ap_a.received)
    sps = [t for t, m in ap_a.received if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert 35 <= len(sps) <= 41  # 20 Hz for ~2 s on the virtual clock
    assert [d.n_mavlink for d in dones_a] == [d.n_mavlink for d in dones_b]
    assert a.read_bytes() == b.read_bytes()
    log = read_flight_log(a)
    assert len(log.records) > 30
    # live CLE from the ground-truth key: the blob tracker is accurate on its own frame, and the
    # controller's (predicted) box for the newest frame stays close despite ~50 ms latency
    cle = [r.cle_px for r in log.records if r.cle_px is not None]
    cle_pred = [r.cle_pred_px for r in log.records if r.cle_pred_px is not None]
    assert len(cle) == len(log.records) and max(cle) < 1.5
    assert cle_pred and sum(cle_pred) / len(cle_pred) < 3.0
    lat = [r.t_done_s - r.t_start_s for r in log.records]
    assert 0.04 < sorted(lat)[len(lat) // 2] < 0.06


def test_mavsdk_backend_with_lockstep_fails_at_start_up_saying_why(tmp_path, capsys):
    """MAVSDK's own wall-clock threads make a tick's message counts unknowable: refused early."""
    from companion.app import CompanionConfig, build_companion
    from companion.cli import main
    from pvtpp.config import ConfigError, from_dict

    log = tmp_path / "f.jsonl"
    rc = main(
        [
            "run",
            "--lockstep",
            "--set",
            "vehicle.backend=mavsdk",
            "--set",
            "tracking.latency=45ms",
            "--log",
            str(log),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 2
    assert "mavsdk" in out and "lockstep" in out and "not deterministic" in out and "pymavlink" in out
    assert not log.exists()  # refused before anything was opened
    with pytest.raises(ConfigError, match="wall-clock threads"):
        from_dict(CompanionConfig, {"lockstep": {"enabled": True}, "vehicle": {"backend": "mavsdk"}})
    cfg = CompanionConfig()  # a config changed in code skips the dataclass check: build refuses it too
    cfg.lockstep.enabled, cfg.vehicle.backend = True, "mavsdk"
    with pytest.raises(ValueError, match="cannot run in lockstep"):
        build_companion(cfg, VirtualClock())
    assert from_dict(CompanionConfig, {"vehicle": {"backend": "mavsdk"}}).vehicle.backend == "mavsdk"


class _LinkWithoutCounts(VehicleLink):
    """A link that keeps the base class's ``wait_received`` (as the MAVSDK backend does)."""

    def poll(self, now_s: float) -> None:
        pass

    def heartbeat(self, now_s: float) -> None:
        pass

    def send_velocity(self, sp, now_s: float) -> None:
        pass

    def send_gimbal(self, sp, now_s: float) -> None:
        pass

    def take_gimbal_control(self, now_s: float) -> None:
        pass

    def engage(self, now_s: float) -> None:
        pass


def test_lockstep_driver_refuses_a_link_that_cannot_count_messages():
    from companion.lockstep import LockstepDriver, LockstepError

    class NoCounts:
        vehicle = _LinkWithoutCounts()
        ground_truth = None

    with pytest.raises(LockstepError, match="cannot be a lockstep participant"):
        LockstepDriver(NoCounts(), session=None, clock=VirtualClock())


def test_base_contracts_for_links_and_sources_that_cannot_wait():
    with pytest.raises(LinkError, match="cannot wait"):
        _LinkWithoutCounts().wait_received(0, 0.0, 0.0)
    cam = SyntheticCamera(VirtualClock())  # frames are made on demand: none arrive, none to wait for
    assert cam.n_arrived == 0
    assert cam.wait_arrived(5, 0.0) is True


class _FakeSession:
    """Just enough of a zenoh session: the tick subscriber's callback and the done publisher."""

    class _Sample:
        def __init__(self, data: bytes) -> None:
            self.payload, self.data = self, data

        def to_bytes(self) -> bytes:
            return self.data

    class _Handle:
        def __init__(self, session, key):
            self.session, self.key = session, key

        def put(self, data: bytes) -> None:
            self.session.put_on[self.key].append(LockstepDone.unpack(data))

        def undeclare(self) -> None:
            self.session.undeclared.append(self.key)

        @property
        def matching_status(self):
            return self.session.Matching(self.session.sim_listening)

        def declare_matching_listener(self, cb):
            self.session.matching_listeners.append(cb)
            return self.session._Handle(self.session, ("matching", self.key))

    @dataclass(frozen=True)
    class Matching:
        matching: bool

    def __init__(self, sim_listening: bool = True) -> None:
        self.callbacks: dict = {}
        self.put_on: dict = {}
        self.undeclared: list = []
        self.sim_listening = sim_listening
        self.matching_listeners: list = []

    def set_sim_listening(self, up: bool) -> None:
        """The simulator's lockstep comes or goes (zenoh calls the matching listeners)."""
        self.sim_listening = up
        for cb in self.matching_listeners:
            cb(self.Matching(up))

    def declare_subscriber(self, key, cb):
        self.callbacks[key] = cb
        return self._Handle(self, key)

    def declare_publisher(self, key, congestion_control=None):
        assert congestion_control is not None, "a lockstep done must never be dropped"
        self.put_on[key] = []
        return self._Handle(self, key)

    def tick(self, tick: LockstepTick) -> None:
        self.callbacks[keys().tick](self._Sample(tick.pack()))


def test_participant_answers_in_order_skips_pre_answered_ticks_and_refuses_a_lost_tick():
    from companion.lockstep import LockstepError, LockstepParticipant, TickHandler, TickReply

    class Handler(TickHandler):
        def __init__(self):
            self.seen = []

        def on_tick(self, tick, stats):
            self.seen.append((tick.tick_index, stats.frames_expected, stats.mavlink_expected))
            return None if tick.tick_index == 0 else TickReply(n_mavlink_sent=tick.tick_index)

    session = _FakeSession()
    p = LockstepParticipant(session, participant="mission", participant_id=2, wait_s=0.01, listen=False)
    assert keys().tick not in session.callbacks  # listen=False: the sim does not start on our account
    p.listen()
    p.answer(0)
    for i in range(3):
        session.tick(LockstepTick(i, i * TICK_NS, frames_in_tick=1, n_mavlink=2))
    h = Handler()
    stats = p.run(h)  # the queue runs dry: on_quiet's default says the sim stopped
    assert h.seen == [(0, 1, 2), (1, 2, 4), (2, 3, 6)]
    dones = session.put_on[keys().done("mission")]
    assert [(d.tick_index, d.n_mavlink, d.participant_id) for d in dones] == [(0, 0, 2), (1, 1, 2), (2, 2, 2)]
    assert (stats.ticks, stats.mavlink_sent) == (2, 3)  # the pre-answered tick 0 is not counted
    session.tick(LockstepTick(4, 4 * TICK_NS, frames_in_tick=0, n_mavlink=0))
    with pytest.raises(LockstepError, match="tick 4 after tick 2"):
        p.run(h)
    p.close()
    assert keys().tick in session.undeclared and keys().done("mission") in session.undeclared


@pytest.mark.parametrize(
    ("reply_at_one", "answered", "ticks"),
    [
        ({"finished": True}, [(0, 0), (1, 0)], 2),
        # the mission's ground station ends a run this way: tick 1 is answered "the run ends
        # here", so the simulator publishes no tick after it and closes once the others answered it
        ({"finished": True, "ends_here": True}, [(0, 0), (1, 0xFFFFFFFF)], 1),
    ],
)
def test_participant_stops_at_the_tick_its_handler_finishes(reply_at_one, answered, ticks):
    from companion.lockstep import LockstepParticipant, TickHandler, TickReply

    class Finishes(TickHandler):
        def on_tick(self, tick, stats):
            return TickReply(**reply_at_one) if tick.tick_index == 1 else TickReply()

        def on_quiet(self):
            raise AssertionError("no wait after the handler finished")

    session = _FakeSession()
    p = LockstepParticipant(session, participant="mission", participant_id=1, wait_s=0.01)
    for i in range(3):
        session.tick(LockstepTick(i, i * TICK_NS, frames_in_tick=0, n_mavlink=0))
    assert p.run(Finishes()).ticks == ticks
    dones = session.put_on[keys().done("mission")]
    assert [(d.tick_index, d.n_mavlink) for d in dones] == answered
    assert [d.ends_here for d in dones] == [n == 0xFFFFFFFF for _, n in answered]


def test_a_reply_that_ends_here_is_a_finished_one_that_sent_nothing():
    from companion.lockstep import TickReply

    with pytest.raises(ValueError, match="ends_here"):
        TickReply(n_mavlink_sent=2, finished=True, ends_here=True)
    with pytest.raises(ValueError, match="ends_here"):
        TickReply(ends_here=True)


def test_a_stop_request_ends_the_tick_wait_at_once():
    """A SIGINT used to wait out the whole tick wait (lockstep.timeout_s) before the companion saw it."""
    from companion.lockstep import LockstepParticipant, TickHandler

    class Waits(TickHandler):
        def on_tick(self, tick, stats):
            raise AssertionError("no tick was sent")

        def on_quiet(self):
            return True  # keep waiting for the simulator

    session = _FakeSession()
    p = LockstepParticipant(session, participant="companion", participant_id=1, wait_s=600.0)
    stop = threading.Event()
    result = []
    th = threading.Thread(target=lambda: result.append(p.run(Waits(), stop)), daemon=True)
    th.start()
    stop.set()
    p.wake()  # what the companion's signal handler does after setting stop
    th.join(timeout=30.0)  # a bound for a broken wake (it would wait 600 s), not a timing window
    assert not th.is_alive() and result and result[0].ticks == 0


class _StepClock:
    """A wall clock that moves ``step_s`` at each look (the start wait's deadline, without waiting)."""

    def __init__(self, step_s: float) -> None:
        self.t, self.step_s = 0.0, step_s

    def now_s(self) -> float:
        t, self.t = self.t, self.t + self.step_s
        return t


def _started_before_the_sim(wait_s: float, start_timeout_s: float, step_s: float):
    """A companion participant whose simulator is not up yet, on a :class:`_StepClock`."""
    from companion.lockstep import LockstepParticipant

    session = _FakeSession(sim_listening=False)
    p = LockstepParticipant(
        session, participant="companion", participant_id=1, wait_s=wait_s,
        start_timeout_s=start_timeout_s, wall=_StepClock(step_s),
    )  # fmt: skip
    return session, p


def test_a_participant_started_before_the_simulator_waits_for_it_not_for_a_tick():
    """Before the simulator's lockstep is up, a quiet queue is its start-up, not its end: the
    participant waits (start_timeout_s) and handles tick 0 once the simulator is there."""
    from companion.lockstep import TickHandler, TickReply

    class FirstTick(TickHandler):
        def on_tick(self, tick, stats):
            return TickReply(finished=True)

        def on_quiet(self):
            raise AssertionError("a simulator that is not up yet is not a quiet one")

    session, p = _started_before_the_sim(wait_s=0.01, start_timeout_s=600.0, step_s=0.0)
    result = []
    th = threading.Thread(target=lambda: result.append(p.run(FirstTick())), daemon=True)
    th.start()
    session.set_sim_listening(True)
    session.tick(LockstepTick(0, 0, frames_in_tick=0, n_mavlink=0))
    th.join(timeout=30.0)  # a bound for a broken wait, not a timing window
    assert not th.is_alive() and result and result[0].ticks == 1
    assert [d.tick_index for d in session.put_on[keys().done("companion")]] == [0]


def test_the_start_wait_is_bounded_by_wall_time():
    from companion.lockstep import LockstepError, TickHandler

    class NoTicks(TickHandler):
        def on_tick(self, tick, stats):
            raise AssertionError("no tick was sent")

    _, p = _started_before_the_sim(wait_s=600.0, start_timeout_s=5.0, step_s=10.0)
    p.wake()  # the first look sets the deadline (t=5); the wake-up makes it look again (t=10)
    with pytest.raises(LockstepError, match="did not come up within 5 s"):
        p.run(NoTicks())


def test_a_participant_stops_when_the_simulator_leaves_without_waiting_out_the_tick_wait():
    """The simulator closing its lockstep (its done subscriber gone) ends the wait at once; the
    ticks it sent before are still handled."""
    from companion.lockstep import LockstepParticipant, TickHandler, TickReply

    class Counts(TickHandler):
        def __init__(self):
            self.seen = []

        def on_tick(self, tick, stats):
            self.seen.append(tick.tick_index)
            return TickReply()

    session = _FakeSession(sim_listening=True)
    p = LockstepParticipant(
        session, participant="companion", participant_id=1, wait_s=600.0, start_timeout_s=600.0
    )
    h = Counts()
    result = []
    th = threading.Thread(target=lambda: result.append(p.run(h)), daemon=True)
    th.start()
    for i in range(2):
        session.tick(LockstepTick(i, i * TICK_NS, frames_in_tick=0, n_mavlink=0))
    session.set_sim_listening(False)
    th.join(timeout=30.0)  # a bound for a broken wake (it would wait 600 s), not a timing window
    assert not th.is_alive() and result and result[0].ticks == 2 and h.seen == [0, 1]


def test_a_ready_participant_says_so_once_the_simulator_listens_and_before_its_first_done():
    """The simulator starts tick 0 on the readies instead of a fixed 0.2 s after the peers connect."""
    from companion.lockstep import LockstepParticipant, TickHandler, TickReply
    from companion.wire import LOCKSTEP_READY_TICK

    class Once(TickHandler):
        def on_tick(self, tick, stats):
            return TickReply(finished=True)

    session = _FakeSession(sim_listening=False)
    p = LockstepParticipant(session, participant="companion", participant_id=1, wait_s=600.0, ready=True)
    assert p.say_ready() is False  # nobody listens yet: a put would reach no one
    assert session.put_on[keys().done("companion")] == []
    session.set_sim_listening(True)  # wakes run(), which says ready at once
    session.tick(LockstepTick(0, 0, frames_in_tick=0, n_mavlink=0))
    assert p.run(Once()).ticks == 1
    assert p.say_ready() is True  # said once only
    dones = [(d.tick_index, d.participant_id) for d in session.put_on[keys().done("companion")]]
    assert dones == [(LOCKSTEP_READY_TICK, 1), (0, 1)]
    # a participant built without ready=True (the mission's) says it only when told to
    quiet = LockstepParticipant(_FakeSession(), participant="mission", participant_id=2, wait_s=0.01)
    assert quiet.run(Once()).ticks == 0 and quiet._ready_said is False
