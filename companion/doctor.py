"""``companion doctor``: the pre-flight checks of a companion config, each with a one-line verdict.

Checks, in order: the Python and numpy here; the inference runtime the tracker and predictor need
(onnxruntime and its providers for an ONNX tracker, torch for the torch ones; pvtpp-m runs on NumPy
where torch is absent); their weights load; the clock source; free disk where the flight log goes;
the vehicle link opens and an autopilot HEARTBEAT arrives within ``--timeout`` s (a serial URL: the
device and its permission first); the camera opens and gives a frame within ``--timeout`` s; on a
Jetson, its model, L4T release and power mode (``nvpmodel -q``) are read. Exit
0 when every check passes, 1 naming the failures, 2 for a bad config.
"""

from __future__ import annotations

import argparse
import platform
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable  # typing.Callable: subscriptable at run time on 3.8

if TYPE_CHECKING:
    from companion.config import CompanionConfig
    from pvtpp.clock import Clock

__all__ = ["CHECKS", "CheckResult", "add_parser", "board_verdict", "run_checks"]

#: free disk (MiB) below which the log check fails (the log grows ~0.2 MiB per minute)
MIN_FREE_MIB = 200.0
#: MAVLink HEARTBEAT fields: MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID (not an autopilot's heartbeat)
_MAV_TYPE_GCS = 6
_MAV_AUTOPILOT_INVALID = 8
MAVLINK2_MAGIC = b"\xfd"


@dataclass(frozen=True)
class CheckResult:
    name: str
    ok: bool
    verdict: str  # one line

    def line(self) -> str:
        return f"{'ok  ' if self.ok else 'FAIL'}  {self.name:<8} {self.verdict}"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def check_python(config: CompanionConfig, clock: Clock, timeout_s: float) -> CheckResult:
    import numpy

    v = sys.version_info
    ok = v >= (3, 8)
    return CheckResult(
        "python",
        ok,
        f"Python {platform.python_version()} ({platform.machine()}), numpy {numpy.__version__}"
        + ("" if ok else "; this build needs Python >= 3.8"),
    )


def _tracker_factory(config: CompanionConfig) -> Any:
    from pvtpp.registries import TRACKERS

    return TRACKERS.load(config.tracking.tracker)


def _onnx_providers(what: str, settings: dict[str, Any] | None, config_class: Any = None) -> tuple[bool, str]:
    """Whether this onnxruntime has one of the providers ``settings`` (a mapping of
    ``config_class``, an OnnxRuntimeConfig or a subclass) asks for, and what to say of it."""
    from pvtpp.onnxrt import OnnxRuntimeConfig

    config_class = config_class or OnnxRuntimeConfig

    try:
        import onnxruntime
    except ImportError:
        return False, f"{what}: onnxruntime is not installed (pip install .[onboard])"
    wanted = config_class(**(settings or {})).providers
    have = onnxruntime.get_available_providers()
    usable = [p for p in wanted if p in have]
    if not usable:
        return False, f"{what}: onnxruntime {onnxruntime.__version__} has none of {wanted}"
    return (
        True,
        f"{what} on onnxruntime {onnxruntime.__version__} ({', '.join(usable)}; available {', '.join(have)})",
    )


def check_runtime(config: CompanionConfig, clock: Clock, timeout_s: float) -> CheckResult:
    from pvtpp.onnxrt import OnnxRuntimeConfig
    from pvtpp.predictors.loading import torch_available
    from pvtpp.registries import PREDICTORS
    from pvtpp.trackers.onnx_runtime import OnnxSiamRPNTracker
    from pvtpp.trackers.siamrpn import SiamRPNTracker

    t = config.tracking
    factory = _tracker_factory(config)
    # a registered class (siamrpn-tiny-adaptive, -lt, the ONNX tracker) or one's classmethod (.tiny)
    owner = factory if isinstance(factory, type) else getattr(factory, "__self__", None)
    parts = []
    if isinstance(owner, type) and issubclass(owner, OnnxSiamRPNTracker):
        ok, said = _onnx_providers(f"tracker {t.tracker}", t.tracker_config, owner.config_class)
        if not ok:
            return CheckResult("runtime", False, said)
        parts.append(said)
    elif isinstance(owner, type) and issubclass(owner, SiamRPNTracker):
        if not torch_available():
            return CheckResult(
                "runtime", False, f"tracker {t.tracker} needs torch (or use siamrpn-tiny-onnx-adaptive-v1)"
            )
        import torch

        parts.append(f"torch {torch.__version__}")
    else:
        parts.append(f"tracker {t.tracker} needs no network runtime")
    if getattr(PREDICTORS.load(t.predictor), "config_class", None) is OnnxRuntimeConfig:
        ok, said = _onnx_providers(f"predictor {t.predictor}", t.predictor_config)
        if not ok:
            return CheckResult("runtime", False, said)
        parts.append(said)
    else:
        parts.append("predictors on " + ("torch" if torch_available() else "NumPy (no torch)"))
    return CheckResult("runtime", True, "; ".join(parts))


def check_weights(config: CompanionConfig, clock: Clock, timeout_s: float) -> CheckResult:
    from companion.factory import (
        configured_predictor,
        configured_tracker,
        features_problem,
        torch_device,
        tracker_needs_ground_truth,
    )

    t = config.tracking
    said = []
    try:
        device = torch_device(t)  # tracking.device: cuda where torch finds no CUDA device fails here
    except ValueError as exc:
        return CheckResult("weights", False, _one_line(exc))
    tracker = None
    if tracker_needs_ground_truth(t.tracker):
        said.append(f"tracker {t.tracker} is built from the simulator's ground truth (not checked)")
    else:
        build_tracker = configured_tracker(config)
        try:
            tracker = build_tracker()
        except Exception as exc:  # any failure to build is the verdict
            return CheckResult("weights", False, f"tracker {t.tracker}: {_one_line(exc)}")
        said.append(f"tracker {t.tracker}")
    try:
        predictor = configured_predictor(config)
    except Exception as exc:  # any failure to build is the verdict
        return CheckResult("weights", False, f"predictor {t.predictor}: {_one_line(exc)}")
    problem = features_problem(config, predictor, tracker)
    if problem is not None:
        return CheckResult("weights", False, problem)
    path = predictor.checkpoint_path
    said.append(f"predictor {t.predictor}" + (f" ({Path(path).name})" if path else ""))
    on = "" if device == "cpu" else f" on {device}"
    return CheckResult("weights", True, ", ".join(said) + " loaded" + on)


def check_clock(config: CompanionConfig, clock: Clock, timeout_s: float) -> CheckResult:
    import time

    if config.lockstep.enabled:
        return CheckResult("clock", True, "lockstep: the simulator's virtual clock")
    info = time.get_clock_info("monotonic")
    a = clock.now_ns()
    b = clock.now_ns()
    if b < a:
        return CheckResult("clock", False, f"the monotonic clock ran backwards ({a} -> {b} ns)")
    return CheckResult(
        "clock", True, f"monotonic ({info.implementation}, resolution {info.resolution * 1e9:.0f} ns)"
    )


def check_log(config: CompanionConfig, clock: Clock, timeout_s: float) -> CheckResult:
    where = Path(config.log.path).resolve().parent
    probe = where
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    free_mib = shutil.disk_usage(probe).free / 2**20
    ok = free_mib >= MIN_FREE_MIB
    return CheckResult(
        "log",
        ok,
        f"{where}: {free_mib:,.0f} MiB free" + ("" if ok else f" (under {MIN_FREE_MIB:.0f} MiB)"),
    )


#: where a Jetson says what it is: the device-tree model and L4T's release file (JetPack 5 is L4T R35)
JETSON_MODEL = Path("proc/device-tree/model")
L4T_RELEASE = Path("etc/nv_tegra_release")


def _l4t_release(text: str) -> str | None:
    """``# R35 (release), REVISION: 4.1, GCID: ...`` -> ``R35.4.1`` (None when it is not that shape)."""
    head = text.splitlines()[0] if text else ""
    parts = [p.strip() for p in head.lstrip("# ").split(",")]
    if not parts or not parts[0].startswith("R"):
        return None
    major = parts[0].split()[0]
    revision = next((p.split(":", 1)[1].strip() for p in parts if p.startswith("REVISION:")), "")
    return f"{major}.{revision}" if revision else major


def board_verdict(root: Path = Path("/"), nvpmodel: str = "nvpmodel", timeout_s: float = 5.0) -> CheckResult:
    """The board: on a Jetson its model, L4T release and power mode (``nvpmodel -q``); elsewhere
    that it is not one. Fails only on a Jetson whose power mode cannot be read (latency figures
    are only comparable at a known mode)."""
    import subprocess

    model_file, release_file = root / JETSON_MODEL, root / L4T_RELEASE
    if not model_file.exists() and not release_file.exists():
        return CheckResult(
            "board", True, f"not a Jetson ({platform.machine()}): no L4T release, no power mode"
        )
    model = (
        model_file.read_bytes().decode(errors="replace").strip("\x00 \n") if model_file.exists() else "Jetson"
    )
    release = _l4t_release(release_file.read_text(errors="replace")) if release_file.exists() else None
    what = f"{model}, L4T {release or 'unknown'}"
    if release is not None and not release.startswith("R35"):
        what += " (not JetPack 5: untested)"
    try:
        out = subprocess.run([nvpmodel, "-q"], capture_output=True, text=True, timeout=timeout_s, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return CheckResult("board", False, f"{what}; power mode unreadable: {_one_line(exc)}")
    lines = [line.strip() for line in out.stdout.splitlines() if line.strip()]
    mode = next((line.split(":", 1)[1].strip() for line in lines if line.startswith("NV Power Mode")), None)
    if out.returncode != 0 or mode is None:
        said = " ".join((out.stderr or out.stdout).split())[:80] or f"exit {out.returncode}"
        return CheckResult("board", False, f"{what}; power mode unreadable: nvpmodel -q: {said}")
    number = next((line for line in lines if line.isdigit()), None)
    return CheckResult("board", True, f"{what}; power mode {mode}" + (f" ({number})" if number else ""))


def check_board(config: CompanionConfig, clock: Clock, timeout_s: float) -> CheckResult:
    return board_verdict(timeout_s=timeout_s)


def _pymavlink_url(url: str) -> str:
    """MAVSDK's ``udpin://HOST:PORT`` forms as pymavlink spells them (the doctor listens with pymavlink)."""
    for scheme in ("udpin", "udpout", "udp", "tcpin", "tcpout", "tcp", "serial"):
        if url.startswith(f"{scheme}://"):
            return f"{scheme}:{url[len(scheme) + 3 :]}"
    return url


def check_vehicle(config: CompanionConfig, clock: Clock, timeout_s: float) -> CheckResult:
    from companion.mavlink_endpoint import check_endpoint, open_mavlink

    url = _pymavlink_url(config.vehicle.url)
    try:
        check_endpoint(url)
        conn = open_mavlink(
            url,
            source_system=config.vehicle.system_id,
            source_component=config.vehicle.component_id,
            dialect="common",
        )
    except Exception as exc:  # the link's failure to open is the verdict
        return CheckResult("vehicle", False, f"{url}: cannot open: {_one_line(exc)}")
    start = clock.now_s()
    try:
        while clock.now_s() - start < timeout_s:
            msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
            if msg is None or msg.type == _MAV_TYPE_GCS or msg.autopilot == _MAV_AUTOPILOT_INVALID:
                continue
            version = 2 if bytes(msg.get_msgbuf()[:1]) == MAVLINK2_MAGIC else 1
            return CheckResult(
                "vehicle",
                True,
                f"{url}: HEARTBEAT from system {msg.get_srcSystem()} (autopilot {msg.autopilot}, "
                f"type {msg.type}, MAVLink {version}) "
                f"after {clock.now_s() - start:.1f} s",
            )
    finally:
        conn.close()
    return CheckResult("vehicle", False, f"{url}: no autopilot HEARTBEAT within {timeout_s:g} s")


def check_camera(config: CompanionConfig, clock: Clock, timeout_s: float) -> CheckResult:
    from companion.sources import open_source

    url = config.camera.url
    kwargs: dict[str, Any] = {"namespace": config.namespace} if url.startswith("zenoh:") else {}
    try:
        source = open_source(url, clock, **kwargs)
    except Exception as exc:  # the source's failure to open is the verdict
        return CheckResult("camera", False, f"{url}: cannot open: {_one_line(exc)}")
    start = clock.now_s()
    try:
        while clock.now_s() - start < timeout_s:
            source.wait_arrived(1, 0.1)
            frames = source.poll()
            if frames:
                f = frames[-1]
                return CheckResult(
                    "camera",
                    True,
                    f"{url}: {f.width_px}x{f.height_px} frame after {clock.now_s() - start:.1f} s",
                )
            if source.exhausted() or source.failure is not None:
                return CheckResult("camera", False, f"{url}: {source.failure or 'no frames (source ended)'}")
    finally:
        source.close()
    return CheckResult("camera", False, f"{url}: no frame within {timeout_s:g} s")


Check = Callable[["CompanionConfig", "Clock", float], CheckResult]
CHECKS: dict[str, Check] = {
    "python": check_python,
    "runtime": check_runtime,
    "weights": check_weights,
    "clock": check_clock,
    "log": check_log,
    "board": check_board,
    "vehicle": check_vehicle,
    "camera": check_camera,
}


def run_checks(
    config: CompanionConfig, clock: Clock, timeout_s: float, skip: frozenset[str] = frozenset()
) -> list[CheckResult]:
    """Every check of :data:`CHECKS` not in ``skip``, in order (a check that raises fails with its error)."""
    out = []
    for name, check in CHECKS.items():
        if name in skip:
            continue
        try:
            out.append(check(config, clock, timeout_s))
        except Exception as exc:  # a doctor reports, it does not crash
            out.append(CheckResult(name, False, _one_line(exc)))
    return out


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "doctor",
        help="pre-flight checks: runtime, weights, clock, log disk, vehicle HEARTBEAT, camera frame",
        description=__doc__.split("\n\n", 1)[1],
    )
    p.add_argument("--config", help="YAML config (as for companion run)")
    p.add_argument("--vehicle", help="vehicle MAVLink URL (overrides vehicle.url)")
    p.add_argument("--camera", help="camera URL (overrides camera.url)")
    p.add_argument("--set", action="append", default=[], metavar="A.B=C", help="override a config key")
    p.add_argument(
        "--timeout",
        type=float,
        default=5.0,
        help="seconds to wait for a HEARTBEAT and for a frame (default 5)",
    )
    p.add_argument(
        "--skip", default="", help=f"comma-separated checks to skip ({', '.join(CHECKS)})", metavar="NAMES"
    )
    p.set_defaults(func=main, lockstep=False)


def main(args: argparse.Namespace) -> int:
    from companion.run_cmd import resolve_config
    from pvtpp.clock import MonotonicClock
    from pvtpp.config import ConfigError

    skip = frozenset(s for s in args.skip.split(",") if s)
    unknown = sorted(skip - set(CHECKS))
    if unknown:
        print(f"companion doctor: error: unknown check(s) {', '.join(unknown)} (known: {', '.join(CHECKS)})")
        return 2
    if not args.timeout > 0:
        print(f"companion doctor: error: --timeout must be > 0, got {args.timeout}")
        return 2
    try:
        config = resolve_config(args)
    except ConfigError as exc:
        print(f"companion doctor: {exc}")
        return 2
    results = run_checks(config, MonotonicClock(), args.timeout, skip)
    for r in results:
        print(r.line(), flush=True)
    failed = [r.name for r in results if not r.ok]
    if failed:
        print(f"companion doctor: {len(failed)} check(s) failed: {', '.join(failed)}")
        return 1
    print(f"companion doctor: all {len(results)} checks passed")
    return 0
