"""``flight-sim serve``: run the simulated vehicle, its MAVLink endpoints and the camera over zenoh.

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

import argparse
import dataclasses
import logging
import math
import select
import threading
from dataclasses import dataclass, field
from typing import Any, Literal

from pvtpp.clock import Clock, MonotonicClock

__all__ = ["ServeConfig", "SimServer", "add_parser", "choose_rates"]

log = logging.getLogger(__name__)

DEFAULT_MAVLINK = ["udpout:127.0.0.1:14540", "udpout:127.0.0.1:14550"]


@dataclass(frozen=True)
class ServeConfig:
    scenario: str | None = None
    scenario_override: str | None = None  # JSON/YAML mapping deep-merged into the scenario
    seed: int | None = None
    mode: Literal["realtime", "lockstep"] = "realtime"
    mavlink: tuple[str, ...] = tuple(DEFAULT_MAVLINK)
    autopilot: Literal["px4", "ardupilot"] = "px4"
    zenoh_listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    zenoh_connect: tuple[str, ...] = ()
    namespace: str = "pvtpp"
    participants: tuple[str, ...] = ()
    lockstep_timeout_s: float = 60.0
    duration_s: float | None = None
    camera: bool = True
    frame_encoding: Literal["bgr8", "jpeg"] = "bgr8"
    jpeg_quality: int = 90
    physics_hz: int | None = None
    control_hz: int = 50
    tlog: str | None = None


def choose_rates(camera_fps: int, control_hz: int = 50, physics_hz: int | None = None):
    """The smallest physics rate >= 300 Hz (or the one asked for) that both grids divide."""
    from flight_sim.timebase import Rates, Timebase

    if physics_hz is None:
        base = math.lcm(int(camera_fps), int(control_hz))
        physics_hz = base * max(1, math.ceil(300 / base))
    return Timebase(Rates(physics_hz=physics_hz, control_hz=control_hz, camera_fps=int(camera_fps)))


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


DEFAULT_SCENARIO = "follow-car-v0"


def _load_scenario(name: str | None, override_path: str | None = None):
    """The scenario (``DEFAULT_SCENARIO`` when no name is given), with an optional override file merged in.

    Unknown ids raise listing the known ones; a bad override file raises naming the file and key.
    """
    from collections.abc import Mapping
    from pathlib import Path

    import yaml

    from flight_sim.scene.scenarios import get_scenario

    scenario = get_scenario(name or DEFAULT_SCENARIO)
    if override_path is None:
        return scenario
    path = Path(override_path)
    try:
        changes = yaml.safe_load(path.read_text())  # JSON is YAML
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: cannot read the scenario override: {exc}") from None
    if not isinstance(changes, Mapping):
        raise ValueError(f"{path}: a scenario override must be a mapping, got {type(changes).__name__}")
    return scenario.override(changes, source=str(path))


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
        from flight_sim.dynamics import WindConfig
        from flight_sim.lockstep import parse_participant
        from flight_sim.mavlink_server import MavlinkLink, VehicleMavlink
        from flight_sim.vehicle import GimbalShakeConfig, SimVehicle, VehicleConfig

        self.config = config
        if scenario is None and (config.scenario is not None or config.camera or config.scenario_override):
            scenario = _load_scenario(config.scenario, config.scenario_override)
        self.scenario = scenario
        seed = config.seed if config.seed is not None else int(getattr(scenario, "seed", 0) or 0)
        self.seed = seed
        if config.camera and world is None:
            if scenario is None:
                raise ValueError("the camera needs a scenario (or run with --no-camera)")
            from flight_sim.scene.world import World

            world = World(scenario, seed)
        self.world = world if config.camera else None
        if self.world is not None and hasattr(self.world, "renderer"):
            _ = self.world.renderer  # build textures now, not inside the first tick
        fps = float(getattr(getattr(scenario, "camera", None), "fps", 30))
        if fps != int(fps):
            raise ValueError(f"camera fps {fps} is not an integer: the frame grid must fall on physics steps")
        self.tb = choose_rates(int(fps), config.control_hz, config.physics_hz)
        self.exposure_s = float(getattr(getattr(scenario, "camera", None), "exposure_s", 0.0))
        vcfg = VehicleConfig(autopilot=config.autopilot, seed=seed)
        if scenario is not None:
            wind = getattr(scenario, "wind", None)
            vcfg = dataclasses.replace(
                vcfg,
                start_ned_m=tuple(float(v) for v in scenario.vehicle_start_ned_m),
                start_yaw_deg=float(scenario.vehicle_start_yaw_deg),
                gimbal_start_pitch_deg=float(getattr(scenario, "gimbal_start_pitch_deg", -30.0)),
                wind=WindConfig(
                    mean_ne_m_s=tuple(float(v) for v in getattr(wind, "mean_ne_m_s", (0.0, 0.0))),
                    gust_std_m_s=float(getattr(wind, "gust_std_m_s", 0.0)),
                ),
            )
            shake = getattr(scenario, "gimbal_shake", None)
            if shake is not None and shake.rms_deg > 0:
                vcfg = dataclasses.replace(
                    vcfg,
                    gimbal_shake=GimbalShakeConfig(shake.rms_deg, shake.freq_hz, shake.damping),
                )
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
        self.links = [
            MavlinkLink(url, i, tlog_path=config.tlog if i == 0 else None)
            for i, url in enumerate(config.mavlink)
        ]
        self.mav = VehicleMavlink(self.vehicle, self.links, self.tb)
        self.clock = clock or MonotonicClock()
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
        self._mount_history = max(2, round(self.exposure_s * self.tb.physics_hz) + 2)
        if self.world is not None or config.mode == "lockstep":
            try:
                self._open_zenoh()
            except RuntimeError:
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
        t_s = t_ns / 1e9
        self.world.step_to(t_s)
        start_step = step - round(self.exposure_s * self.tb.physics_hz)
        start = self._mounts.get(start_step) if start_step != step else None
        image, gt = self.world.render(
            self._as_pose(self._mounts[step]),
            t_s,
            frame_index,
            None if start is None else self._as_pose(start),
        )
        gt = dataclasses.replace(gt, frame_index=frame_index, t_capture_ns=t_ns)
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
        header = FrameHeader(
            frame_index=frame_index,
            t_capture_ns=t_ns,
            encoding=enc,
            width_px=int(intr.width_px),
            height_px=int(intr.height_px),
            fx_px=float(intr.fx_px),
            fy_px=float(intr.fy_px),
            cx_px=float(intr.cx_px),
            cy_px=float(intr.cy_px),
            # body-relative gimbal angles (the device itself is horizon-stabilised in roll/pitch)
            gimbal_roll_deg=-math.degrees(s.roll_rad),
            gimbal_pitch_deg=g.actual_pitch_deg - math.degrees(s.pitch_rad),
            gimbal_yaw_deg=g.actual_yaw_deg,
            vehicle_roll_deg=math.degrees(s.roll_rad),
            vehicle_pitch_deg=math.degrees(s.pitch_rad),
            vehicle_yaw_deg=math.degrees(s.yaw_rad),
            vehicle_north_m=s.north_m,
            vehicle_east_m=s.east_m,
            vehicle_down_m=s.down_m,
            payload_len=0,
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
            if self.tb.is_frame_step(step):
                self._publish_frame(step)

    def _apply(self, msgs: list, link) -> None:
        for m in msgs:
            self.mav.handle(m, link)

    def _poll_all(self, timeout_s: float = 0.0) -> None:
        if timeout_s > 0.0:
            fds = [fd for fd in (lk._fileno() for lk in self.links) if fd is not None]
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
        for link in self.links:
            link.close()
        if self.lockstep is not None:
            self.lockstep.close()
        if self._session is not None:
            self._session.close()
            self._session = None


# ---------------------------------------------------------------------- CLI
def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "serve",
        help="run the simulated vehicle (MAVLink autopilot + gimbal) and publish camera frames over zenoh",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--scenario", default=None, help="scenario id (see `flight-sim list`)")
    p.add_argument(
        "--scenario-override",
        default=None,
        metavar="FILE",
        help="JSON/YAML mapping deep-merged into the scenario",
    )
    p.add_argument("--seed", type=int, default=None, help="seed (default: the scenario's)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--realtime",
        dest="mode",
        action="store_const",
        const="realtime",
        help="pace to the wall clock (default)",
    )
    mode.add_argument(
        "--lockstep",
        dest="mode",
        action="store_const",
        const="lockstep",
        help="virtual time, lockstep protocol",
    )
    p.set_defaults(mode=None)
    p.add_argument(
        "--mavlink",
        action="append",
        default=None,
        metavar="URL",
        help="MAVLink endpoint, repeatable; the first is the companion link "
        f"(default: {' '.join(DEFAULT_MAVLINK)})",
    )
    p.add_argument(
        "--autopilot", choices=["px4", "ardupilot"], default=None, help="mode profile (default px4)"
    )
    p.add_argument(
        "--zenoh-listen", action="append", default=None, metavar="ENDPOINT", help="default tcp/127.0.0.1:7447"
    )
    p.add_argument("--zenoh-connect", action="append", default=None, metavar="ENDPOINT")
    p.add_argument("--namespace", default=None, help="zenoh key prefix (default pvtpp)")
    p.add_argument(
        "--lockstep-participant",
        action="append",
        default=None,
        metavar="NAME[=SYSID[:COMPID]]",
        help="wait for this participant every tick (repeatable); none = run free",
    )
    p.add_argument(
        "--lockstep-timeout",
        type=float,
        default=None,
        metavar="S",
        help="wall seconds before a stalled tick fails (default 60)",
    )
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S simulated seconds")
    p.add_argument("--no-camera", action="store_true", help="MAVLink only: render and publish no frames")
    p.add_argument("--frame-encoding", choices=["bgr8", "jpeg"], default=None)
    p.add_argument("--physics-hz", type=int, default=None)
    p.add_argument("--control-hz", type=int, default=None)
    p.add_argument(
        "--tlog", default=None, metavar="FILE", help="write the companion link's traffic (.tlog, sim time)"
    )
    p.add_argument("--config", default=None, metavar="FILE", help="YAML ServeConfig (unknown keys rejected)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    p.set_defaults(func=_run_cli)


def _run_cli(args: argparse.Namespace) -> int:
    from flight_sim.lockstep import LockstepTimeout
    from flight_sim.timebase import RatesError
    from pvtpp.config import ConfigError, load_config

    try:
        cfg = load_config(ServeConfig, args.config, args.set)
    except ConfigError as exc:
        print(f"flight-sim serve: {exc}")
        return 2
    given = {  # command-line options win over the config file
        "scenario": args.scenario,
        "scenario_override": args.scenario_override,
        "seed": args.seed,
        "mode": args.mode,
        "mavlink": tuple(args.mavlink) if args.mavlink else None,
        "autopilot": args.autopilot,
        "zenoh_listen": tuple(args.zenoh_listen) if args.zenoh_listen else None,
        "zenoh_connect": tuple(args.zenoh_connect) if args.zenoh_connect else None,
        "namespace": args.namespace,
        "participants": tuple(args.lockstep_participant) if args.lockstep_participant else None,
        "lockstep_timeout_s": args.lockstep_timeout,
        "duration_s": args.duration,
        "camera": False if args.no_camera else None,
        "frame_encoding": args.frame_encoding,
        "physics_hz": args.physics_hz,
        "control_hz": args.control_hz,
        "tlog": args.tlog,
    }
    cfg = dataclasses.replace(cfg, **{k: v for k, v in given.items() if v is not None})
    try:
        server = SimServer(cfg)
    except (ValueError, KeyError, RatesError, RuntimeError) as exc:
        print(f"flight-sim serve: {exc}")
        return 2
    print(
        f"flight-sim serve: {cfg.mode}, autopilot {cfg.autopilot}, MAVLink {', '.join(cfg.mavlink)}, "
        f"physics {server.tb.physics_hz} Hz, control {server.tb.rates.control_hz} Hz, camera "
        f"{server.tb.rates.camera_fps if server.world is not None else 'off'}",
        flush=True,
    )
    try:
        stats = server.run()
    except KeyboardInterrupt:
        stats = server.stats
    except LockstepTimeout as exc:
        print(f"flight-sim serve: {exc}")
        return 3
    finally:
        server.close()
    print(
        f"flight-sim serve: {stats.sim_s:.2f} s simulated in {stats.wall_s:.2f} s wall "
        f"(x{stats.real_time_factor:.1f}), {stats.frames} frames, MAVLink sent {stats.mavlink_sent}, "
        f"received {stats.mavlink_received}, bad data {stats.bad_data}"
    )
    return 0
