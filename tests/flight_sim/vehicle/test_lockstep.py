"""Lockstep: a scripted participant drives the sim tick by tick; two runs with one seed are identical."""

import hashlib
import math
import queue
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from companion.wire import (
    GroundTruth,
    LockstepDone,
    LockstepTick,
    Visibility,
    decode_frame,
    keys,
    zenoh_config,
)

from .conftest import Client

NAN = float("nan")


class Participant:
    """The companion side of the protocol, scripted: a fixed MAVLink message schedule per tick."""

    def __init__(self, mav_port: int, zenoh_endpoint: str, name: str = "companion") -> None:
        import zenoh

        self.client = Client(mav_port)  # bind the MAVLink socket before subscribing to ticks
        self.session = zenoh.open(zenoh_config(connect=[zenoh_endpoint]))
        k = keys()
        self.frames: list[tuple[int, int, str]] = []
        self.gts: list[bytes] = []
        self.headers: list = []
        self.ticks: queue.Queue = queue.Queue()
        self._lock = threading.Lock()
        self.session.declare_subscriber(k.frames, self._on_frame)
        self.session.declare_subscriber(k.ground_truth, self._on_gt)
        self.session.declare_subscriber(
            k.tick, lambda s: self.ticks.put(LockstepTick.unpack(s.payload.to_bytes()))
        )
        self.done_pub = self.session.declare_publisher(k.done(name))
        self.mav_log = hashlib.sha256()
        self.n_mav = 0
        self.telemetry: list = []
        self.errors: list[str] = []

    def _on_frame(self, sample) -> None:
        header, img = decode_frame(sample.payload.to_bytes())
        with self._lock:
            self.headers.append(header)
            self.frames.append(
                (header.frame_index, header.t_capture_ns, hashlib.sha256(img.tobytes()).hexdigest())
            )

    def _on_gt(self, sample) -> None:
        with self._lock:
            self.gts.append(sample.payload.to_bytes())

    def _collect(self, n_frames_total: int, n_mav_total: int, timeout_s: float = 20.0) -> None:
        t_end = time.monotonic() + timeout_s
        pending = []
        while True:
            with self._lock:
                have_frames = len(self.frames)
            if have_frames >= n_frames_total and self.n_mav + len(pending) >= n_mav_total:
                break
            if time.monotonic() > t_end:
                raise AssertionError(
                    f"participant starved: frames {have_frames}/{n_frames_total}, mav {self.n_mav}"
                )
            m = self.client.conn.recv_msg()
            if m is None:
                time.sleep(0.0002)
                continue
            pending.append(m)
        for m in sorted(pending, key=lambda m: (m.get_seq() - pending[0].get_seq()) % 256):
            self.mav_log.update(m.get_msgbuf())
            self.telemetry.append(m)
        self.n_mav += len(pending)

    def messages_for(self, tick: int, t_ns: int) -> list:
        """What the scripted companion sends at ``tick`` (a function of the tick only)."""
        mav = self.client.mav
        tb = t_ns // 1_000_000
        out = []
        if tick == 2:
            out.append(
                mav.command_long_encode(
                    1, 1, mavlink.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, 0, -2, -2, -1, -1, 0, 0, 0
                )
            )
        if tick >= 5:
            out.append(
                mav.set_position_target_local_ned_encode(
                    tb, 1, 1, 8, 1479, 0, 0, 0, 3.0, 0.0, -0.5, 0, 0, 0, 0, 0.2
                )
            )
        if tick == 8:
            out.append(mav.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
        if tick >= 10 and tick % 2 == 0:
            out.append(
                mav.gimbal_manager_set_pitchyaw_encode(
                    1, 1, 0, 0, NAN, NAN, math.radians(-5), math.radians(12)
                )
            )
        return out

    def run(self, n_ticks: int) -> None:
        frames_total = mav_total = 0
        try:
            for _ in range(n_ticks):
                tick = self.ticks.get(timeout=30)
                frames_total += tick.frames_in_tick
                mav_total += tick.n_mavlink
                self._collect(frames_total, mav_total)
                msgs = self.messages_for(tick.tick_index, tick.t_ns)
                for m in msgs:
                    self.client.mav.send(m)
                self.done_pub.put(LockstepDone(tick.tick_index, len(msgs), 245 * 256 + 190).pack())
        except Exception as exc:  # reported by the test thread
            self.errors.append(repr(exc))

    def close(self) -> None:
        self.session.close()
        self.client.close()


def _run(
    tmp_path,
    tag: str,
    mav_port: int,
    zenoh_port: int,
    seed: int,
    duration_s: float = 3.0,
    render_overlap: bool = False,
):
    from flight_sim.serve import ServeConfig, SimServer

    endpoint = f"tcp/127.0.0.1:{zenoh_port}"
    tlog = tmp_path / f"{tag}.tlog"
    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v0",
            seed=seed,
            mode="lockstep",
            mavlink=(f"udpout:127.0.0.1:{mav_port}",),
            zenoh_listen=(endpoint,),
            participants=("companion",),
            lockstep_timeout_s=20.0,
            duration_s=duration_s,
            tlog=str(tlog),
            render_overlap=render_overlap,
        )
    )
    part = Participant(mav_port, endpoint)
    n_ticks = round(duration_s * srv.tb.rates.control_hz) + 1
    th = threading.Thread(target=part.run, args=(n_ticks,), daemon=True)
    th.start()
    try:
        stats = srv.run()
    finally:
        srv.close()
    th.join(timeout=30)
    part.close()
    assert not part.errors, part.errors
    state = srv.vehicle.state
    return {
        "stats": stats,
        "mav": part.mav_log.hexdigest(),
        "frames": part.frames,
        "gt": hashlib.sha256(b"".join(part.gts)).hexdigest(),
        "tlog": hashlib.sha256(tlog.read_bytes()).hexdigest(),
        "telemetry": part.telemetry,
        "final": (state.north_m, state.east_m, state.down_m, state.yaw_rad),
        "gimbal": (srv.vehicle.gimbal.pitch_deg, srv.vehicle.gimbal.yaw_deg),
        "mode": srv.vehicle.autopilot.mode.name,
        "headers": part.headers,
        "gt0": GroundTruth.unpack(part.gts[0]),
    }


def test_lockstep_two_runs_same_seed_are_bit_identical(tmp_path):
    a = _run(tmp_path, "a", 14640, 17501, seed=3)
    b = _run(tmp_path, "b", 14641, 17502, seed=3)
    # the participant's commands were applied at their ticks: offboard flight north-east-ish, gimbal moved
    assert a["mode"] == "OFFBOARD"
    assert a["stats"].frames == 91 and len(a["frames"]) == 91
    assert [f[0] for f in a["frames"]] == list(range(91))
    assert a["frames"][30][1] == 1_000_000_000  # frame 30 exposed at t = 1 s exactly
    assert a["gimbal"][0] < -51.3 - 5.0 and a["gimbal"][1] > 12.0
    # frame headers: intrinsics of the scenario camera, the pose the frame was taken from
    h0 = a["headers"][0]
    assert (h0.width_px, h0.height_px) == (640, 480)
    assert abs(h0.fx_px - 320.0 / math.tan(math.radians(40.0))) < 1e-6
    assert abs(h0.vehicle_down_m - -25.0) < 0.2 and abs(h0.vehicle_north_m - -20.0) < 0.2
    assert abs(h0.gimbal_pitch_deg + h0.vehicle_pitch_deg - -51.3) < 0.5  # body-relative + body = horizon
    # the scenario aims the camera at the target: frame 0 sees it near the image centre
    gt0 = a["gt0"]
    assert gt0.frame_index == 0 and gt0.t_capture_ns == 0
    assert gt0.visibility == Visibility.IN_VIEW
    cx, cy = gt0.x_px + gt0.w_px / 2, gt0.y_px + gt0.h_px / 2
    assert abs(cx - 320) < 80 and abs(cy - 240) < 80, (cx, cy)
    acks = [m for m in a["telemetry"] if m.get_type() == "COMMAND_ACK"]
    assert [(m.command, m.result) for m in acks] == [(1001, 0), (176, 0)]
    # ... and everything is identical between the two runs
    for key in ("mav", "gt", "tlog", "final", "gimbal"):
        assert a[key] == b[key], key
    assert a["frames"] == b["frames"]
    # another seed gives other frames (the test can tell runs apart)
    c = _run(tmp_path, "c", 14642, 17503, seed=4, duration_s=0.5)
    assert c["frames"][:10] != a["frames"][:10]


def test_render_overlap_serves_the_same_bytes(tmp_path):
    """--render-overlap draws the ground on a second thread: every frame, ground truth and MAVLink
    byte as the serial path's."""
    a = _run(tmp_path, "serial", 14643, 17504, seed=3, duration_s=1.0)
    b = _run(tmp_path, "overlap", 14644, 17505, seed=3, duration_s=1.0, render_overlap=True)
    assert len(a["frames"]) == 31
    for key in ("frames", "mav", "gt", "tlog", "final"):
        assert a[key] == b[key], key


def test_lockstep_stalled_participant_fails_loudly():
    from flight_sim.lockstep import LockstepTimeout
    from flight_sim.serve import ServeConfig, SimServer

    srv = SimServer(
        ServeConfig(
            mode="lockstep",
            camera=False,
            mavlink=("udpout:127.0.0.1:14643",),
            zenoh_listen=("tcp/127.0.0.1:17504",),
            participants=("ghost",),
            lockstep_timeout_s=1.0,
            duration_s=1.0,
        )
    )
    try:
        with pytest.raises(LockstepTimeout, match="ghost"):
            srv.run()
    finally:
        srv.close()


class MissionParticipant:
    """A second participant on the GCS link (like the missions runner): never counts, answers done(k, 0)."""

    def __init__(self, mav_port: int, zenoh_endpoint: str) -> None:
        import zenoh
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{mav_port}", source_system=255, source_component=190, dialect="common"
        )
        self.session = zenoh.open(zenoh_config(connect=[zenoh_endpoint]))
        self.ticks: queue.Queue = queue.Queue()
        self.session.declare_subscriber(
            keys().tick, lambda s: self.ticks.put(LockstepTick.unpack(s.payload.to_bytes()))
        )
        self.done_pub = self.session.declare_publisher(keys().done("mission"))
        self.acks: list = []
        self.errors: list[str] = []

    def run(self, n_ticks: int) -> None:
        try:
            for _ in range(n_ticks):
                tick = self.ticks.get(timeout=30)
                while (m := self.conn.recv_match(type="COMMAND_ACK", blocking=False)) is not None:
                    self.acks.append((tick.tick_index, m.command, m.result))
                if tick.tick_index == 20:  # cap the speed below the companion's 3 m/s setpoint
                    self.conn.mav.command_long_send(
                        1, 1, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 2.0, -1, 0, 0, 0, 0
                    )
                self.done_pub.put(LockstepDone(tick.tick_index, 0, 2).pack())
        except Exception as exc:
            self.errors.append(repr(exc))

    def close(self) -> None:
        self.session.close()
        self.conn.close()


def _run_two(mav_port: int, gcs_port: int, zenoh_port: int):
    from flight_sim.serve import ServeConfig, SimServer

    endpoint = f"tcp/127.0.0.1:{zenoh_port}"
    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v0",
            seed=3,
            mode="lockstep",
            camera=False,
            mavlink=(f"udpout:127.0.0.1:{mav_port}", f"udpout:127.0.0.1:{gcs_port}"),
            zenoh_listen=(endpoint,),
            participants=("companion", "mission=255:190"),
            lockstep_timeout_s=20.0,
            duration_s=2.0,
        )
    )
    mission = MissionParticipant(gcs_port, endpoint)  # binds its socket; subscribes to ticks before...
    part = Participant(mav_port, endpoint)  # ...the companion, whose frames/ticks the sim waits for
    threads = [threading.Thread(target=p.run, args=(101,), daemon=True) for p in (part, mission)]
    for th in threads:
        th.start()
    try:
        srv.run()
    finally:
        srv.close()
    for th in threads:
        th.join(timeout=30)
    part.close()
    mission.close()
    assert not part.errors and not mission.errors, part.errors + mission.errors
    s = srv.vehicle.state
    return (
        mission.acks,
        srv.vehicle.autopilot.limits.max_speed_xy_m_s,
        (s.north_m, s.east_m, s.v_north_m_s, s.v_east_m_s),
        part.mav_log.hexdigest(),
    )


def test_lockstep_bare_and_explicit_participants_on_two_links():
    a = _run_two(14645, 14647, 17506)
    b = _run_two(14649, 14657, 17507)
    acks, vmax, final, _ = a
    assert acks == [(21, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0)]  # applied at tick 20, ACK seen at 21
    assert vmax == 2.0
    assert 1.5 < math.hypot(final[2], final[3]) < 2.3  # the 3 m/s setpoint is capped at 2 m/s
    assert a == b
