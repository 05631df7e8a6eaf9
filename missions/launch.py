"""The mission's children: the ports and options of a run, the command lines and config files of
``flight-sim serve`` and ``companion run``, and their start under the :class:`Supervisor`.

A mission's target override goes to the simulator as a file in the run folder
(``scenario_override.json``), named on its command line with ``--scenario-override``.
"""

from __future__ import annotations

import json
import logging
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from companion.mavlink_ids import COMPONENT_ONBOARD_COMPUTER
from missions.gcs import GCS_COMPID, GCS_SYSID
from missions.procs import ManagedProcess, Supervisor
from missions.spec import MissionSpec
from pvtpp.records.mission import FLIGHT_LOG, GROUND_TRUTH, SUMMARY

__all__ = [
    "FLIGHT_LOG",
    "GROUND_TRUTH",
    "RAW_VIDEO",
    "SCENARIO_OVERRIDE",
    "SUMMARY",
    "RunnerOptions",
    "RunnerPorts",
    "check_companion_config",
    "companion_argv",
    "companion_config",
    "ephemeral_port_range",
    "ports_at_risk",
    "sim_argv",
    "start_companion",
    "start_simulator",
    "udp_url",
]

log = logging.getLogger(__name__)

COMPANION_SYSID = 1

# the files of a run folder
RAW_VIDEO = "camera_raw.mp4"
SCENARIO_OVERRIDE = "scenario_override.json"

#: where Linux says which local ports it hands to outgoing connections
EPHEMERAL_RANGE_FILE = Path("/proc/sys/net/ipv4/ip_local_port_range")


@dataclass(frozen=True)
class RunnerPorts:
    """Where the processes meet; distinct blocks let parallel runs share one machine."""

    vehicle_port: int = 14540  # sim autopilot <-> companion vehicle link
    gcs_port: int = 14550  # sim autopilot -> runner (GCS)
    camera_port: int = 14551  # companion camera component -> runner (GCS)
    zenoh_endpoint: str = "tcp/127.0.0.1:7447"  # the sim listens, companion and runner connect

    @classmethod
    def block(cls, mavlink_base: int, zenoh_port: int) -> RunnerPorts:
        return cls(mavlink_base, mavlink_base + 1, mavlink_base + 2, f"tcp/127.0.0.1:{zenoh_port}")

    def for_run(self, index: int) -> RunnerPorts:
        """The ports of run ``index`` of a parallel grid: run 0 keeps these; run ``i`` moves the
        MAVLink ports up by ``i`` whole blocks of 10 wide enough to hold all three, and the zenoh
        port up by ``i``, so the runs of one grid never share a port."""
        if index == 0:
            return self
        mav = (self.vehicle_port, self.gcs_port, self.camera_port)
        step = 10 * ((max(mav) - min(mav)) // 10 + 1)
        host, _, port = self.zenoh_endpoint.rpartition(":")
        return RunnerPorts(*(p + step * index for p in mav), zenoh_endpoint=f"{host}:{int(port) + index}")


def ephemeral_port_range(path: Path = EPHEMERAL_RANGE_FILE) -> tuple[int, int] | None:
    """The local port range the OS picks outgoing connections' ports from (Linux; None where it is
    not said or cannot be read)."""
    try:
        lo, hi = (int(v) for v in path.read_text().split())
    except (OSError, ValueError):
        return None
    return (lo, hi) if 0 < lo <= hi else None


def ports_at_risk(ports: RunnerPorts, ephemeral: tuple[int, int] | None) -> list[int]:
    """The ports of ``ports`` inside ``ephemeral``: any outgoing connection on the machine (another
    flight's, a browser's) may hold one when a child comes to bind it, and that child then fails
    at start ("Address already in use")."""
    if ephemeral is None:
        return []
    mine = [ports.vehicle_port, ports.gcs_port, ports.camera_port]
    zport = ports.zenoh_endpoint.rpartition(":")[2]
    if zport.isdigit():
        mine.append(int(zport))
    return sorted(p for p in mine if ephemeral[0] <= p <= ephemeral[1])


@dataclass(frozen=True)
class RunnerOptions:
    ports: RunnerPorts = field(default_factory=RunnerPorts)
    python: str = sys.executable
    connect_timeout_s: float = 90.0  # wall: start-up of both processes (imports, JSBSim, torch)
    stall_timeout_s: float = 60.0  # wall: simulated time not advancing
    ack_timeout_s: float = 30.0  # wall: waiting for a COMMAND_ACK
    takeoff_timeout_sim_s: float = 60.0
    land_timeout_sim_s: float = 60.0  # a bound: the wait ends at touchdown, or early with the reason
    acquire_timeout_sim_s: float = 30.0
    camera_sync_timeout_s: float = 2.0  # wall: waiting for the companion's camera heartbeat (lockstep)
    stop_timeout_s: float = 10.0
    wait_landed: bool = True
    autopilot: str = "px4"
    #: a MAVLink 2 signing key file (64 hex characters): the simulator, the companion's vehicle and
    #: GCS links and the runner's GCS links all sign and refuse unsigned messages (None: unsigned)
    signing_key: str | None = None
    extra_sim_args: tuple[str, ...] = ()
    extra_companion_args: tuple[str, ...] = ()
    lost_min_frames: int = 5
    #: record the camera stream and write DIR/annotated.mp4 (ground truth, estimate, CLE)
    video: bool = False
    #: the simulator renders during the landing too (else, in lockstep, its camera pauses in the
    #: descent: nothing there is scored, and without frames the landing flies ~3x faster; kept on
    #: with ``video``)
    camera_while_landing: bool = False
    #: draw the run's plots (cle.png, trajectory.png) in a thread, so that the caller can fly its
    #: next run meanwhile; :func:`missions.summary.wait_for_plots` waits for them (compare, demo)
    background_plots: bool = False
    #: the modules run as ``python -m MODULE``; tests substitute small stand-ins
    sim_module: str = "flight_sim.cli"
    companion_module: str = "companion.cli"


def udp_url(port: int, direction: str) -> str:
    return f"{direction}:127.0.0.1:{port}"


def sim_argv(spec: MissionSpec, ports: RunnerPorts, out_dir: Path, opts: RunnerOptions) -> list[str]:
    """``flight-sim serve`` for this mission; writes the target override file when there is one."""
    argv = [
        opts.python,
        "-m",
        opts.sim_module,
        "serve",
        "--scenario",
        spec.scenario,
        "--seed",
        str(spec.seed),
        "--lockstep" if spec.clock == "lockstep" else "--realtime",
        "--mavlink",
        udp_url(ports.vehicle_port, "udpout"),
        "--mavlink",
        udp_url(ports.gcs_port, "udpout"),
        "--autopilot",
        opts.autopilot,
        "--zenoh-listen",
        ports.zenoh_endpoint,
    ]
    if spec.clock == "lockstep":
        argv += [
            "--control-hz",
            "50",
            "--lockstep-participant",
            f"companion={COMPANION_SYSID}:{COMPONENT_ONBOARD_COMPUTER}",
            "--lockstep-participant",
            f"mission={GCS_SYSID}:{GCS_COMPID}",
        ]
    if spec.target.path is not None:
        override = out_dir / SCENARIO_OVERRIDE
        override.write_text(json.dumps({"target": {"path": spec.target.path}}, indent=2))
        argv += ["--scenario-override", str(override)]
    if spec.clock == "lockstep" and not (opts.camera_while_landing or opts.video):
        argv.append("--no-camera-while-landing")
    if opts.signing_key is not None:
        argv += ["--signing-key", opts.signing_key]
    return argv + list(opts.extra_sim_args)


def companion_config(spec: MissionSpec, ports: RunnerPorts, out_dir: Path) -> dict[str, Any]:
    """The companion's YAML config (``companion.app.CompanionConfig``) for this mission."""
    lat = spec.latency_spec
    latency = lat.profile if lat.profile is not None else f"{lat.fixed_ms:g}ms"
    host, _, port = ports.zenoh_endpoint.removeprefix("tcp/").rpartition(":")
    tracking: dict[str, Any] = {
        "tracker": spec.tracker.name,
        "predictor": spec.predictor.name,
        "latency": latency,
        "seed": spec.seed,
    }
    if spec.tracker.checkpoint is not None:
        tracking["tracker_checkpoint"] = str(spec.tracker.checkpoint)
    if spec.tracker.config is not None:
        tracking["tracker_config"] = dict(spec.tracker.config)
    if spec.predictor.checkpoint is not None:
        tracking["predictor_checkpoint"] = str(spec.predictor.checkpoint)
    extra: dict[str, Any] = {}
    if spec.control.geofence_radius_m is not None:
        extra["safety"] = {"limits": {"geofence_radius_m": spec.control.geofence_radius_m}}
    return {
        **extra,
        "vehicle": {"url": udp_url(ports.vehicle_port, "udpin")},
        "camera": {"url": f"zenoh://{host}:{port}"},
        "gcs": {"url": udp_url(ports.camera_port, "udpout")},
        "tracking": tracking,
        "control": {"follow": {"standoff_m": spec.control.standoff_m}},
        "log": {"path": str(out_dir / FLIGHT_LOG)},
        # short: after the simulator stops, the companion notices within this many wall seconds
        "lockstep": {"enabled": spec.clock == "lockstep", "timeout_s": 5.0},
    }


def check_companion_config(cfg: dict[str, Any], source: str) -> None:
    """Type-check the config with the companion's own dataclasses, when it is installed."""
    try:
        from companion.app import CompanionConfig
    except ImportError:
        log.warning("companion is not installed: its config is not checked before the start")
        return
    from pvtpp.config import from_dict

    from_dict(CompanionConfig, cfg, source=source)


def companion_argv(spec: MissionSpec, ports: RunnerPorts, out_dir: Path, opts: RunnerOptions) -> list[str]:
    """``companion run`` for this mission; writes (after checking it) its ``companion.yaml``."""
    cfg_path = out_dir / "companion.yaml"
    cfg = companion_config(spec, ports, out_dir)
    if opts.signing_key is not None:  # each link its own signing link id (the GCS's are 3 and 4)
        cfg["vehicle"]["signing"] = {"key_file": opts.signing_key, "link_id": 1}
        cfg["gcs"]["signing"] = {"key_file": opts.signing_key, "link_id": 2}
    check_companion_config(cfg, str(cfg_path))
    cfg_path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    argv = [opts.python, "-m", opts.companion_module, "run", "--config", str(cfg_path)]
    if spec.clock == "lockstep":
        argv.append("--lockstep")
    return argv + list(opts.extra_companion_args)


def _child_env() -> dict[str, str]:
    return {**os.environ, "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"}


def start_simulator(sup: Supervisor, spec: MissionSpec, out_dir: Path, opts: RunnerOptions) -> None:
    argv = sim_argv(spec, opts.ports, out_dir, opts)
    sup.start(ManagedProcess("flight-sim", argv, out_dir / "flight_sim.log", env=_child_env()))


def start_companion(sup: Supervisor, spec: MissionSpec, out_dir: Path, opts: RunnerOptions) -> None:
    argv = companion_argv(spec, opts.ports, out_dir, opts)
    sup.start(
        ManagedProcess(
            "companion",
            argv,
            out_dir / "companion.log",
            env=_child_env(),
            fatal_markers=("companion run: cannot start",),
        )
    )
