"""``companion run``: fly the tracking companion (real time, or lockstep with flight_sim)."""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from typing import TYPE_CHECKING

from pvtpp.cliutil import add_config_arguments

if TYPE_CHECKING:
    from companion.app import Companion
    from companion.config import CompanionConfig
    from pvtpp.clock import VirtualClock

log = logging.getLogger(__name__)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run the companion: camera -> tracker -> predictor -> MAVLink setpoints",
        description=(
            "Run the companion. With no options it works against `flight-sim serve`: vehicle "
            "udpin:0.0.0.0:14540, camera from the default zenoh frame key (tcp/127.0.0.1:7447), "
            "GCS udpout:127.0.0.1:14550."
        ),
    )
    p.add_argument("--vehicle", help="vehicle MAVLink URL (overrides vehicle.url)")
    p.add_argument("--camera", help="camera URL: zenoh:, file:, device:N, rtsp://, gst:, replay:")
    p.add_argument("--gcs", help="GCS MAVLink URL for the camera component (overrides gcs.url)")
    p.add_argument("--log", help="flight log path (overrides log.path)")
    p.add_argument("--lockstep", action="store_true", help="lockstep with flight_sim on a virtual clock")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    add_config_arguments(
        p,
        "YAML CompanionConfig (unknown keys are rejected)",
        "CompanionConfig",
        "tracking.predictor=kf",
        applied="--config, --set and the options above",
    )
    p.set_defaults(func=main)


def resolve_config(args: argparse.Namespace):
    from companion.config import CompanionConfig
    from pvtpp.config import load_config

    overrides = list(args.set)
    for flag, key in (
        ("vehicle", "vehicle.url"),
        ("camera", "camera.url"),
        ("gcs", "gcs.url"),
        ("log", "log.path"),
    ):
        value = getattr(args, flag, None)
        if value is not None:
            overrides.append(f"{key}={value}")
    if args.lockstep:
        overrides.append("lockstep.enabled=true")
    # URLs contain ':' which YAML would parse as mappings in some forms: quote them
    fixed = []
    for o in overrides:
        k, _, v = o.partition("=")
        if k.endswith((".url", ".path")) and not v.startswith(("'", '"')):
            v = "'" + v.replace("'", "''") + "'"
        fixed.append(f"{k}={v}")
    return load_config(CompanionConfig, args.config, fixed)


def main(args: argparse.Namespace) -> int:
    from pvtpp.config import ConfigError

    try:
        config = resolve_config(args)
    except ConfigError as exc:
        print(f"companion run: {exc}")
        return 2
    if args.print_config:
        import yaml

        from pvtpp.config import to_dict

        print(yaml.safe_dump(to_dict(config), sort_keys=False))
        return 0
    from companion.app import run_realtime
    from companion.factory import build_companion
    from pvtpp.clock import MonotonicClock, VirtualClock

    clock = VirtualClock() if config.lockstep.enabled else MonotonicClock()
    try:
        companion = build_companion(config, clock)
    except ConfigError as exc:  # a setting the run cannot meet (e.g. gt-noise outside a simulation)
        print(f"companion run: {exc}")
        return 2
    except Exception as exc:  # a CLI reports start-up failures as one line, not a traceback
        print(f"companion run: cannot start: {type(exc).__name__}: {exc}")
        return 1
    stop = threading.Event()
    wakers: list = []  # what must look at ``stop`` at once (a lockstep wait for the next tick)

    def _stop(signum, frame):
        stop.set()
        for wake in wakers:
            wake()

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    code = 0
    try:
        if config.lockstep.enabled:
            if companion.session is None:
                print("companion run: --lockstep needs a zenoh camera (camera.url zenoh:...)")
                return 2
            code = run_lockstep(companion, config, clock, stop, wakers)
            # the flight is over (the simulator left, or we were told to stop): a stop request
            # during the interpreter's exit would only turn this exit code into -2
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        else:
            code = run_realtime(companion, stop, args.duration)  # it held the vehicle on the way out
            if code != 0:
                print("companion run: stopped on a failure after holding the vehicle (see the log)")
    finally:
        s = companion.stats
        p = companion.pipeline.stats
        companion.close()
        print(
            f"frames {p.frames_in}, processed {p.processed}, stale dropped {p.dropped_stale}, "
            f"search hints {p.hints_used} (off the frame {p.hints_off_frame}), "
            f"skipped {companion.source.stats.skipped}, setpoints {s.velocity_sent}, records {s.records} "
            f"-> {config.log.path}"
        )
    from pvtpp.cliutil import skip_interpreter_teardown

    skip_interpreter_teardown()  # all closed and written: `python -m companion.cli` ends at once
    return code


def run_lockstep(
    companion: Companion,
    config: CompanionConfig,
    clock: VirtualClock,
    stop: threading.Event,
    wakers: list | None = None,
) -> int:
    """Fly as the simulator's lockstep participant until it stops or ``stop``: the exit code.

    On the way out a vehicle still being followed is told to hold (one that is not has been
    streaming the hold already); a failure (lockstep broken, the camera lost, a step raising)
    holds and returns 1.
    """
    from companion.lockstep import LockstepDriver

    driver = LockstepDriver(
        companion,
        companion.session,
        clock,
        namespace=config.namespace,
        participant=config.lockstep.participant,
        participant_id=config.lockstep.participant_id,
        timeout_s=config.lockstep.timeout_s,
        wait_ground_truth=config.lockstep.wait_ground_truth,
        # the simulator may start with us (a mission starts both at once): "not up yet" waits up to
        # start_timeout_s, a tick that does not come once it is up waits timeout_s
        start_timeout_s=config.lockstep.start_timeout_s,
    )
    if wakers is not None:
        wakers.append(driver.wake)  # a stop request ends the tick wait at once
    try:
        stats = driver.run(stop)
    except Exception as exc:  # fatal: hold first, then one line (the log has the traceback)
        log.exception("lockstep flight failed: %s", exc)
        companion.hold_and_say(f"companion error: holding ({type(exc).__name__})")
        print(f"companion run: stopped on a failure after holding the vehicle: {type(exc).__name__}: {exc}")
        return 1
    finally:
        driver.close()
    if companion.supervisor.following:
        companion.hold_and_say("companion stopping: holding")
    print(f"lockstep: {stats.ticks} ticks, {stats.mavlink_sent} MAVLink messages sent")
    return 0
