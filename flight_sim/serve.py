"""``flight-sim serve``: run the simulated vehicle, its MAVLink endpoints and the camera over zenoh.

The sub-command's parser and runner; the loop is :class:`flight_sim.sim_server.SimServer`, its
configuration :class:`flight_sim.serve_config.ServeConfig` (both importable from here too).
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import threading

from flight_sim.serve_config import DEFAULT_MAVLINK, ServeConfig, config_yaml
from flight_sim.sim_server import SimServer
from flight_sim.timebase import choose_rates
from pvtpp.cliutil import add_config_arguments, skip_interpreter_teardown

__all__ = ["ServeConfig", "SimServer", "add_parser", "choose_rates"]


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
    p.add_argument(
        "--no-camera-while-landing",
        action="store_true",
        help="pause the camera during a landing descent (LAND, RTL's last leg): no frames, no ground "
        "truth; it resumes if the descent is left",
    )
    p.add_argument(
        "--render-overlap",
        action="store_true",
        default=None,
        help="draw each frame's ground on a second thread while the bodies and the ground truth are "
        "computed (the same pixels; faster only with a free core)",
    )
    p.add_argument(
        "--render-half-res-ground",
        action="store_true",
        default=None,
        help="draw the ground's detail and clouds at half resolution: faster, but other pixels than the "
        "reference renderer (flights differ)",
    )
    p.add_argument("--frame-encoding", choices=["bgr8", "jpeg"], default=None)
    p.add_argument("--physics-hz", type=int, default=None)
    p.add_argument("--control-hz", type=int, default=None)
    p.add_argument(
        "--tlog", default=None, metavar="FILE", help="write the companion link's traffic (.tlog, sim time)"
    )
    p.add_argument(
        "--signing-key",
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing key file (64 hex characters): sign every message, accept only signed ones",
    )
    add_config_arguments(
        p,
        "YAML ServeConfig (unknown keys rejected)",
        "ServeConfig",
        "physics_hz=240",
        applied="--config, --set and the options above",
    )
    p.set_defaults(func=_run_cli)


def _run_cli(args: argparse.Namespace) -> int:
    from flight_sim.lockstep import LockstepTimeout
    from flight_sim.timebase import RatesError
    from pvtpp.config import load_config

    cfg = load_config(ServeConfig, args.config, args.set)  # a ConfigError: one line and exit 2 (cliutil)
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
        "camera_while_landing": False if args.no_camera_while_landing else None,
        "frame_encoding": args.frame_encoding,
        "physics_hz": args.physics_hz,
        "control_hz": args.control_hz,
        "tlog": args.tlog,
        "signing_key": args.signing_key,
        "render_overlap": args.render_overlap,
        "render_half_res_ground": args.render_half_res_ground,
    }
    cfg = dataclasses.replace(cfg, **{k: v for k, v in given.items() if v is not None})
    if args.print_config:
        print(config_yaml(cfg), end="")
        return 0
    main_thread = threading.current_thread() is threading.main_thread()
    if main_thread:
        # SIGINT stops the server (a mission's stop, Ctrl-C) even when it was started with SIGINT
        # ignored, as a non-interactive shell starts a background job: Python then installs no
        # handler, and the stop waited for the SIGTERM that follows 10 s later
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        server = SimServer(cfg)
    except (ValueError, KeyError, RatesError, RuntimeError) as exc:
        print(f"flight-sim serve: {exc}")
        return 2
    old_wakeup = None
    try:  # from here on a SIGINT ends the run with the server closed
        if main_thread and server.lockstep is not None:
            # a signal that zenoh's threads receive still ends the lockstep's waits (they select on this pipe)
            old_wakeup = signal.set_wakeup_fd(server.lockstep.wake_fd)
        print(
            f"flight-sim serve: {cfg.mode}, autopilot {cfg.autopilot}, MAVLink {', '.join(cfg.mavlink)}, "
            f"physics {server.tb.physics_hz} Hz, control {server.tb.rates.control_hz} Hz, camera "
            f"{server.tb.rates.camera_fps if server.world is not None else 'off'}",
            flush=True,
        )
        stats = server.run()
    except KeyboardInterrupt:
        stats = server.stats
    except LockstepTimeout as exc:
        print(f"flight-sim serve: {exc}")
        return 3
    finally:
        if old_wakeup is not None:
            signal.set_wakeup_fd(old_wakeup)
        server.close()
    print(
        f"flight-sim serve: {stats.sim_s:.2f} s simulated in {stats.wall_s:.2f} s wall "
        f"(x{stats.real_time_factor:.1f}), {stats.frames} frames, MAVLink sent {stats.mavlink_sent}, "
        f"received {stats.mavlink_received}, bad data {stats.bad_data}"
    )
    skip_interpreter_teardown()  # closed and written: `python -m flight_sim.cli` ends at once
    return 0
