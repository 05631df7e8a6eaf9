"""``companion doctor`` against the real simulator (a serial cable of two ptys, frames over zenoh on
127.0.0.1) and its one-line verdicts and exit codes when something is missing."""

from __future__ import annotations

import dataclasses
import threading

import pytest

from companion.config import CompanionConfig
from companion.doctor import CHECKS, board_verdict, run_checks
from companion.factory import predictor_settings
from pvtpp.clock import MonotonicClock
from pvtpp.config import ConfigError, from_dict
from pvtpp.predictors.loading import torch_available
from tests.blocked_imports import run_without
from tests.companion.test_serial_link import Cable

ZENOH_PORT = 47393


def _config(**sections) -> CompanionConfig:
    return from_dict(CompanionConfig, sections)


def test_every_check_passes_against_flight_sim_over_a_serial_cable_and_zenoh():
    from flight_sim.serve import ServeConfig, SimServer

    cable = Cable()
    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v0",
            mavlink=(f"serial:{cable.sim_dev}:921600",),
            zenoh_listen=(f"tcp/127.0.0.1:{ZENOH_PORT}",),
            duration_s=60,
        )
    )
    sim = threading.Thread(target=srv.run, daemon=True)
    sim.start()
    config = _config(
        vehicle={"url": f"serial:{cable.companion_dev}:921600"},
        camera={"url": f"zenoh://127.0.0.1:{ZENOH_PORT}"},
        tracking={"tracker": "siamrpn-tiny-onnx"},
    )
    try:
        results = {r.name: r for r in run_checks(config, MonotonicClock(), timeout_s=20.0)}
    finally:
        srv.stop()
        sim.join(timeout=10)
        srv.close()
        cable.close()
    assert list(results) == list(CHECKS)
    assert all(r.ok for r in results.values()), [r.line() for r in results.values()]
    assert all("\n" not in r.line() for r in results.values())
    assert "HEARTBEAT from system 1" in results["vehicle"].verdict
    assert "MAVLink 2" in results["vehicle"].verdict
    assert "640x480 frame" in results["camera"].verdict
    assert "onnxruntime" in results["runtime"].verdict
    assert "tracker siamrpn-tiny-onnx" in results["weights"].verdict


def test_a_missing_device_silence_and_a_bad_camera_fail_in_one_line_each(tmp_path):
    config = _config(
        vehicle={"url": f"serial:{tmp_path / 'ttyTHS1'}:921600"},
        camera={"url": str(tmp_path / "missing.mp4")},
        tracking={
            "tracker": "siamrpn-tiny-onnx",
            "tracker_config": {"providers": ["TensorrtExecutionProvider"]},
        },
    )
    results = {r.name: r for r in run_checks(config, MonotonicClock(), timeout_s=0.3)}
    assert not results["vehicle"].ok and "does not exist" in results["vehicle"].verdict
    assert not results["camera"].ok and "missing.mp4" in results["camera"].verdict
    assert not results["runtime"].ok and "TensorrtExecutionProvider" in results["runtime"].verdict
    assert not results["weights"].ok and "none of the providers" in results["weights"].verdict
    quiet = dataclasses.replace(config.vehicle, url="udpin:127.0.0.1:47394")
    r = CHECKS["vehicle"](dataclasses.replace(config, vehicle=quiet), MonotonicClock(), 0.3)
    assert not r.ok and r.verdict == "udpin:127.0.0.1:47394: no autopilot HEARTBEAT within 0.3 s"


@pytest.mark.parametrize("tracker", ["default", "siamrpn-tiny-lt-v1", "siamrpn-tiny-v1"])
def test_the_runtime_check_knows_a_torch_siamrpn_tracker_registered_as_a_class_or_a_classmethod(tracker):
    r = CHECKS["runtime"](_config(tracking={"tracker": tracker}), MonotonicClock(), 1.0)
    assert r.ok and r.verdict.startswith("torch "), r.verdict


@pytest.mark.parametrize(
    ("tracker", "settings"),
    [
        ("siamrpn-tiny-onnx-v1", {"threads": 1}),
        (
            "siamrpn-tiny-onnx-adaptive-v1",
            {"template_update": {"rate": 0.2}, "providers": ["CPUExecutionProvider"]},
        ),
    ],
)
def test_the_runtime_check_reads_an_onnx_trackers_settings_as_its_own_config(tracker, settings):
    config = _config(tracking={"tracker": tracker, "tracker_config": settings})
    r = CHECKS["runtime"](config, MonotonicClock(), 1.0)
    assert r.ok and r.verdict.startswith(f"tracker {tracker} on onnxruntime"), r.verdict


def test_the_cli_exits_1_naming_the_failures_and_runs_without_the_extras():
    code = "from companion.cli import main\nsys.exit(main())\n"
    args = ["doctor", "--skip", "vehicle,camera", "--set", "tracking.tracker=siamrpn-r50"]
    out = run_without(["torch"], code, args=args)
    text = out.stdout.decode()
    assert out.returncode == 1, out.stderr.decode()
    assert "FAIL  runtime  tracker siamrpn-r50 needs torch" in text
    assert "check(s) failed: runtime, weights" in text
    checked = [line.split()[1] for line in text.splitlines() if line.startswith(("ok", "FAIL"))]
    assert checked == ["python", "runtime", "weights", "clock", "log", "board"]  # vehicle and camera skipped
    ok = run_without(
        ["torch", "jsbsim", "zenoh", "mavsdk", "matplotlib"],
        code,
        args=["doctor", "--skip", "vehicle,camera", "--set", "tracking.tracker=siamrpn-tiny-onnx"],
    )
    assert ok.returncode == 0, ok.stdout.decode() + ok.stderr.decode()
    assert "predictors on NumPy (no torch)" in ok.stdout.decode()
    bad = run_without([], code, args=["doctor", "--skip", "nonsense"])
    assert bad.returncode == 2 and b"unknown check(s) nonsense" in bad.stdout


def test_the_onnx_predictors_runtime_and_weights_are_checked_with_their_providers():
    config = _config(
        tracking={
            "tracker": "siamrpn-tiny-onnx",
            "predictor": "pvtpp-mv-onnx",
            "predictor_config": {"providers": ["TensorrtExecutionProvider", "CPUExecutionProvider"]},
        }
    )
    ok = {
        r.name: r
        for r in run_checks(config, MonotonicClock(), timeout_s=0.3, skip=frozenset({"vehicle", "camera"}))
    }
    assert ok["runtime"].ok and "predictor pvtpp-mv-onnx on onnxruntime" in ok["runtime"].verdict
    assert ok["weights"].ok and "predictor pvtpp-mv-onnx (pvtpp_mv_onnx)" in ok["weights"].verdict
    only_trt = dataclasses.replace(
        config.tracking, predictor_config={"providers": ["TensorrtExecutionProvider"]}
    )
    bad = {
        r.name: r
        for r in run_checks(
            dataclasses.replace(config, tracking=only_trt),
            MonotonicClock(),
            0.3,
            skip=frozenset({"vehicle", "camera"}),
        )
    }
    assert not bad["runtime"].ok
    assert bad["runtime"].verdict.startswith("predictor pvtpp-mv-onnx: onnxruntime")
    assert not bad["weights"].ok and "none of the providers" in bad["weights"].verdict
    typo = dataclasses.replace(config.tracking, predictor="pvtpp-m", predictor_config={"threads": 2})
    with pytest.raises(ConfigError, match="tracking.predictor_config.*takes no config"):
        predictor_settings(dataclasses.replace(config, tracking=typo))


def _jetson_root(
    tmp_path, release="# R35 (release), REVISION: 4.1, GCID: 33958178, BOARD: t186ref, EABI: aarch64"
):
    (tmp_path / "proc/device-tree").mkdir(parents=True)
    (tmp_path / "proc/device-tree/model").write_bytes(b"NVIDIA Jetson AGX Xavier Developer Kit\x00")
    (tmp_path / "etc").mkdir()
    (tmp_path / "etc/nv_tegra_release").write_text(release + "\n")
    return tmp_path


def _script(path, body):
    path.write_text("#!/bin/sh\n" + body + "\n")
    path.chmod(0o755)
    return str(path)


def test_the_board_check_reads_a_jetsons_model_release_and_power_mode(tmp_path):
    root = _jetson_root(tmp_path / "root")
    maxn = _script(tmp_path / "nvpmodel", 'echo "NV Power Mode: MAXN"; echo 0')
    r = board_verdict(root, maxn)
    assert r.ok and r.verdict == "NVIDIA Jetson AGX Xavier Developer Kit, L4T R35.4.1; power mode MAXN (0)"
    mode30 = _script(
        tmp_path / "nvp30",
        'echo "NVPM WARN: fan mode is not set!"; echo "NV Power Mode: MODE_30W_ALL"; echo 3',
    )
    assert board_verdict(root, mode30).verdict.endswith("power mode MODE_30W_ALL (3)")
    jp4 = _jetson_root(tmp_path / "jp4", "# R32 (release), REVISION: 7.1, GCID: 29818004")
    assert "L4T R32.7.1 (not JetPack 5: untested); power mode MAXN" in board_verdict(jp4, maxn).verdict


def test_the_board_check_fails_on_a_jetson_whose_power_mode_cannot_be_read(tmp_path):
    root = _jetson_root(tmp_path / "root")
    denied = _script(tmp_path / "nvpmodel", 'echo "NVPM ERROR: failed to open /dev/nvpmodel" >&2; exit 1')
    r = board_verdict(root, denied)
    assert not r.ok
    assert r.verdict.endswith("power mode unreadable: nvpmodel -q: NVPM ERROR: failed to open /dev/nvpmodel")
    gone = board_verdict(root, str(tmp_path / "no-such-nvpmodel"))
    assert not gone.ok and "power mode unreadable: FileNotFoundError" in gone.verdict


def test_the_board_check_passes_off_a_jetson(tmp_path):
    r = board_verdict(tmp_path, str(tmp_path / "never-run"))
    assert (
        r.ok
        and r.verdict.startswith("not a Jetson (")
        and r.verdict.endswith("no L4T release, no power mode")
    )


@pytest.mark.parametrize(
    "predictor", ["pvtpp-mv-onnx"] + (["pvtpp-mv"] if torch_available() else [])
)  # the onboard install has no torch: only the ONNX one loads there
def test_a_visual_predictor_on_a_tracker_without_features_fails_the_weights_check(predictor):
    config = _config(tracking={"tracker": "opencv-mil-v1", "predictor": predictor})
    got = {
        r.name: r
        for r in run_checks(config, MonotonicClock(), timeout_s=0.3, skip=frozenset({"vehicle", "camera"}))
    }
    assert not got["weights"].ok
    assert (
        f"predictor '{predictor}' needs the tracker's template and search features" in got["weights"].verdict
    )
    assert "tracker 'opencv-mil-v1' gives none" in got["weights"].verdict
    fine = _config(tracking={"tracker": "opencv-mil-v1", "predictor": "pvtpp-m"})
    got = {
        r.name: r
        for r in run_checks(fine, MonotonicClock(), timeout_s=0.3, skip=frozenset({"vehicle", "camera"}))
    }
    assert got["weights"].ok, got["weights"].verdict
