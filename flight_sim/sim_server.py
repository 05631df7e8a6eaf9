"""The simulated vehicle, its MAVLink endpoints and the camera over zenoh, for one run (``flight-sim serve``).

:class:`SimServer` owns the loop. Time is the physics-step grid of :class:`flight_sim.timebase.Timebase`;
at every step telemetry that is due is sent and, on the camera grid, a frame is rendered from the
gimbal camera's pose and published with its ground truth. Two ways to pace it:

* ``realtime``: each step waits for an injected wall clock (``MonotonicClock``); incoming MAVLink
  is applied as it arrives, at the current step.
* ``lockstep``: simulated time is virtual; at every control tick the lockstep protocol
  (:mod:`flight_sim.lockstep`) decides when to go on, and the participants' messages are applied
  at the tick. With no participants it runs as fast as it can. Same scenario + seed = same bytes.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import select
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from companion.mavlink_signing import LinkSigning, load_signing_key
from flight_sim.serve_config import ServeConfig, load_scenario
from flight_sim.timebase import choose_rates
from pvtpp.clock import Clock, MonotonicClock

__all__ = ["RunStats", "SimServer"]

log = logging.getLogger(__name__)


@dataclass
class RunStats:
    ticks: int = 0
    steps: int = 0
    frames: int = 0
    mavlink_sent: list[int] = field(default_factory=list)
    mavlink_received: list[int] = field(default_factory=list)
    bad_data: int = 0
    wall_s: float = 0.0
    sim_s: float = 0.0

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.inf


class SimServer:
    """The simulated vehicle + its MAVLink links + the camera publisher, for one run."""

    def __init__(
        self,
        config: ServeConfig,
        *,
        world: Any = None,
        scenario: Any = None,
        clock: Clock | None = None,
        wall_clock: Clock | None = None,
    ) -> None:
        from flight_sim.lockstep import parse_participant
        from flight_sim.mavlink import MavlinkLink, VehicleMavlink
        from flight_sim.vehicle import SimVehicle, VehicleConfig

        self.config = config
        if scenario is None and (config.scenario is not None or config.camera or config.scenario_override):
            scenario = load_scenario(config.scenario, config.scenario_override)
        self.scenario = scenario
        seed = config.seed if config.seed is not None else int(getattr(scenario, "seed", 0) or 0)
        self.seed = seed
        if config.camera and world is None:
            if scenario is None:
                raise ValueError("the camera needs a scenario (or run with --no-camera)")
            from flight_sim.scene.world import World

            world = World(scenario, seed, half_res_ground=config.render_half_res_ground)
        self.world = world if config.camera else None
        fps = float(getattr(getattr(scenario, "camera", None), "fps", 30))
        if fps != int(fps):
            raise ValueError(f"camera fps {fps} is not an integer: the frame grid must fall on physics steps")
        self.tb = choose_rates(int(fps), config.control_hz, config.physics_hz)
        vcfg = VehicleConfig(autopilot=config.autopilot, seed=seed)
        if scenario is not None:
            vcfg = dataclasses.replace(
                vcfg,
                start_ned_m=tuple(float(v) for v in scenario.vehicle_start_ned_m),
                start_yaw_deg=float(scenario.vehicle_start_yaw_deg),
                gimbal_start_pitch_deg=float(getattr(scenario, "gimbal_start_pitch_deg", -30.0)),
            )
            for name in ("wind", "gimbal_shake"):  # the scenario's own specs drive the vehicle
                spec = getattr(scenario, name, None)
                if spec is not None:
                    vcfg = dataclasses.replace(vcfg, **{name: spec})
        self.vehicle = SimVehicle(self.tb, vcfg)
        if not config.mavlink:
            raise ValueError("at least one MAVLink endpoint is needed")
        self.participants = [parse_participant(p) for p in config.participants]
        if self.participants and config.mode != "lockstep":
            raise ValueError("--lockstep-participant needs --lockstep")
        if self.participants and config.mavlink[0].startswith(("udpin:", "udp:")):
            raise ValueError(
                f"lockstep participants need the first --mavlink to send from the start (udpout: or tcp:), "
                f"not {config.mavlink[0]!r}: a udpin link drops everything until its peer speaks"
            )
        self.clock = clock or MonotonicClock()
        key = load_signing_key(config.signing_key) if config.signing_key else None
        self.links = [
            MavlinkLink(
                url,
                i,
                tlog_path=config.tlog if i == 0 else None,
                signing=None
                if key is None
                else LinkSigning(key, self.clock, link_id=i, name=f"MAVLink {url}"),
            )
            for i, url in enumerate(config.mavlink)
        ]
        self.mav = VehicleMavlink(self.vehicle, self.links, self.tb)
        self.wall = wall_clock or (self.clock if config.mode == "realtime" else MonotonicClock())
        self.stats = RunStats()
        self._stop = threading.Event()
        self._session = None
        self._frames_pub = self._gt_pub = None
        self.lockstep = None
        self._frames_since_tick = 0
        self._sent_at_tick = 0
        self._t0_ns = 0
        self._next_lag_warning_ns = 0
        self._mounts: dict = {}
        # render_overlap: the ground pass of each frame runs on this thread while the main one places
        # the bodies and computes the ground truth (the same bytes: World.render's ``pool``)
        self._render_pool = (
            ThreadPoolExecutor(max_workers=1, thread_name_prefix="render")
            if self.world is not None and config.render_overlap
            else None
        )
        # motion blur needs the mount pose this many physics steps before the frame's step
        self._blur_steps = scenario.camera.exposure_steps(self.tb.physics_hz) if self.world is not None else 0
        self._mount_history = max(2, self._blur_steps + 2)
        if self.world is not None or config.mode == "lockstep":
            try:
                self._open_zenoh()
            except RuntimeError:
                self.close()
                raise
        if self.world is not None and hasattr(self.world, "renderer"):
            # build the textures now, not inside the first tick, and once zenoh listens: a mission
            # starts the companion with us, so the companion's start-up overlaps this (nothing is
            # published before run(), which waits for the participants)
            try:
                _ = self.world.renderer
            except BaseException:
                self.close()
                raise

    # ------------------------------------------------------------------ zenoh
    def _open_zenoh(self) -> None:
        import zenoh

        from companion.wire import keys, zenoh_config
        from flight_sim.lockstep import Lockstep

        cfg = self.config
        try:
            self._session = zenoh.open(
                zenoh_config(listen=list(cfg.zenoh_listen), connect=list(cfg.zenoh_connect))
            )
        except Exception as exc:  # zenoh raises its own ZError (e.g. the port is taken)
            raise RuntimeError(f"zenoh could not open (listen {list(cfg.zenoh_listen)}): {exc}") from exc
        k = keys(cfg.namespace)
        if self.world is not None:
            block = zenoh.CongestionControl.BLOCK
            self._frames_pub = self._session.declare_publisher(k.frames, congestion_control=block)
            self._gt_pub = self._session.declare_publisher(k.ground_truth, congestion_control=block)
        if cfg.mode == "lockstep":
            self.lockstep = Lockstep(
                self._session, self.participants, namespace=cfg.namespace, timeout_s=cfg.lockstep_timeout_s
            )

    # ------------------------------------------------------------------ camera
    @staticmethod
    def _as_pose(m):
        from flight_sim.scene.camera import CameraPose

        return CameraPose(m.north_m, m.east_m, m.down_m, m.roll_deg, m.pitch_deg, m.yaw_deg)

    def _record_mount(self, step: int) -> None:
        """Keep the last few camera poses: motion blur needs the pose at the start of the exposure."""
        self._mounts[step] = self.vehicle.camera_mount()
        self._mounts.pop(step - self._mount_history, None)

    def _publish_frame(self, step: int) -> None:
        from companion.wire import FrameEncoding, FrameHeader, encode_frame

        frame_index = self.tb.frame_at_step(step)
        t_ns = self.tb.t_ns(step)
        start_step = step - self._blur_steps
        start = self._mounts.get(start_step) if start_step != step else None
        image, gt = self.world.capture(
            t_ns,
            frame_index,
            self._as_pose(self._mounts[step]),
            None if start is None else self._as_pose(start),
            pool=self._render_pool,
        )
        intr = self.world.intrinsics
        s = self.vehicle.state
        g = self.vehicle.gimbal
        enc = FrameEncoding.BGR8
        payload = image
        if self.config.frame_encoding == "jpeg":
            import cv2

            ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(self.config.jpeg_quality)])
            if not ok:
                raise RuntimeError(f"frame {frame_index}: JPEG encoding failed")
            enc, payload = FrameEncoding.JPEG, buf.tobytes()
        header = FrameHeader.at_pose(
            frame_index,
            t_ns,
            enc,
            intr,
            # body-relative gimbal angles (the device itself is horizon-stabilised in roll/pitch)
            gimbal_rpy_deg=(
                -math.degrees(s.roll_rad),
                g.actual_pitch_deg - math.degrees(s.pitch_rad),
                g.actual_yaw_deg,
            ),
            vehicle_rpy_deg=(math.degrees(s.roll_rad), math.degrees(s.pitch_rad), math.degrees(s.yaw_rad)),
            vehicle_ned_m=(s.north_m, s.east_m, s.down_m),
        )
        self._gt_pub.put(gt.pack())
        self._frames_pub.put(encode_frame(header, payload))
        self._frames_since_tick += 1
        self.stats.frames += 1

    # ------------------------------------------------------------------ loop
    def stop(self) -> None:
        self._stop.set()

    def _emit(self, step: int) -> None:
        self.mav.emit_due(step)
        if self.world is not None:
            self._record_mount(step)
            if self.tb.is_frame_step(step) and (
                self.config.camera_while_landing or not self.vehicle.autopilot.landing
            ):
                self._publish_frame(step)

    def _apply(self, msgs: list, link) -> None:
        for m in msgs:
            self.mav.handle(m, link)

    def _poll_all(self, timeout_s: float = 0.0) -> None:
        if timeout_s > 0.0:
            fds = [fd for fd in (lk.fileno() for lk in self.links) if fd is not None]
            if fds:
                select.select(fds, [], [], timeout_s)
        for link in self.links:
            self._apply(link.poll(), link)

    def _realtime_wait(self, t_ns: int) -> None:
        while not self._stop.is_set():
            remaining = (self._t0_ns + t_ns - self.clock.now_ns()) / 1e9
            if remaining <= 0:
                if remaining < -0.5 and t_ns >= self._next_lag_warning_ns:
                    log.warning(
                        "real time: the simulation is %.1f s behind the wall clock (CPU too slow)", -remaining
                    )
                    self._next_lag_warning_ns = t_ns + 10_000_000_000
                self._poll_all()
                return
            self._poll_all(min(remaining, 0.005))

    def run(self) -> RunStats:
        """Run until :meth:`stop` or ``duration_s`` of simulated time; returns what happened."""
        from companion.wire import LockstepTick

        cfg = self.config
        tb = self.tb
        lockstep = cfg.mode == "lockstep"
        max_step = None if cfg.duration_s is None else round(cfg.duration_s * tb.physics_hz)
        if self.lockstep is not None:
            self.lockstep.wait_for_participants()
        wall0 = self.wall.now_s()
        self._t0_ns = self.clock.now_ns() - tb.t_ns(self.vehicle.step_index)  # sim time 0 on the clock
        step = self.vehicle.step_index
        tick = step // tb.steps_per_tick
        link0 = self.links[0]
        try:
            if not lockstep:
                self._realtime_wait(tb.t_ns(step))
            self._emit(step)
            while not self._stop.is_set():
                t_ns = tb.t_ns(step)
                # --- control tick at `step`
                if lockstep:
                    n = link0.sent - self._sent_at_tick
                    self._sent_at_tick = link0.sent
                    self.lockstep.publish_tick(LockstepTick(tick, t_ns, self._frames_since_tick, n))
                    self._frames_since_tick = 0
                    # participants' messages for this tick first (all of them are in once each has
                    # answered done), then whatever else arrived on any link before that point: a
                    # participant on another link (e.g. a GCS) sends before its done, so its messages
                    # are applied at this tick too
                    if self.lockstep.participants:
                        self._apply(self.lockstep.wait(tick, link0), link0)
                        others, self.lockstep.others = self.lockstep.others, []
                    else:
                        others = link0.poll()
                    self._apply(others, link0)
                    for link in self.links[1:]:
                        self._apply(link.poll(), link)
                self.stats.ticks += 1
                if max_step is not None and step >= max_step:
                    break
                if lockstep and self.lockstep.ended_at is not None:  # a participant ended the run here
                    break
                for _ in range(tb.steps_per_tick):
                    self.vehicle.step()
                    step += 1
                    if not lockstep:
                        self._realtime_wait(tb.t_ns(step))
                    self._emit(step)
                tick += 1
        finally:
            self.stats.steps = step
            self.stats.sim_s = tb.t_ns(step) / 1e9
            self.stats.wall_s = self.wall.now_s() - wall0
            self.stats.mavlink_sent = [lk.sent for lk in self.links]
            self.stats.mavlink_received = [lk.received for lk in self.links]
            self.stats.bad_data = sum(lk.bad_data for lk in self.links)
        return self.stats

    def close(self) -> None:
        if getattr(self, "_render_pool", None) is not None:
            self._render_pool.shutdown()
            self._render_pool = None
        for link in self.links:
            link.close()
        if self.lockstep is not None:
            self.lockstep.close()
        if self._session is not None:
            self._session.close()
            self._session = None
