"""The onboard selection: the tests that run on Python 3.8 (JetPack 5) with only ``.[onboard]``
installed (no torch, jsbsim, zenoh, mavsdk, matplotlib, tqdm).

A pytest plugin, in one place: ``python3.8 -m pytest -p tests.onboard.selection`` (what ``make test``
runs in ``.venv38``) collects the files of :data:`ONBOARD_FILES` and this folder, and deselects the
tests of :data:`LEFT_OUT` (they need the simulator, torch or another extra: they run on 3.11 with
the main suite, as does everything else). A listed file or test that no longer exists stops the run
(a stale list would otherwise test less than it says).
"""

from __future__ import annotations

import fnmatch
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent

#: test files that import nothing outside the onboard install at module level
ONBOARD_FILES = (
    "tests/pvtpp/test_clock.py",
    "tests/pvtpp/test_cliutil.py",
    "tests/pvtpp/test_config.py",
    "tests/pvtpp/test_devices.py",
    "tests/pvtpp/test_fieldchecks.py",
    "tests/pvtpp/test_gt_noise.py",
    "tests/pvtpp/test_records.py",
    "tests/pvtpp/test_registry.py",
    "tests/pvtpp/test_schedule.py",
    "tests/pvtpp/test_stable_view.py",
    "tests/pvtpp/test_types.py",
    "tests/pvtpp/bench/test_flight_scoring.py",
    "tests/pvtpp/bench/test_latency.py",
    "tests/pvtpp/bench/test_pairing_metrics.py",
    "tests/pvtpp/bench/test_rawio.py",
    "tests/pvtpp/predictors/test_constant_velocity.py",
    "tests/pvtpp/predictors/test_kalman.py",
    "tests/pvtpp/predictors/test_numpy_weights.py",
    "tests/pvtpp/predictors/test_onnx_predictors.py",
    "tests/companion/test_arrivals.py",
    "tests/companion/test_attitude.py",
    "tests/companion/test_box_gate.py",
    "tests/companion/test_camera_commands_hostile.py",
    "tests/companion/test_camera_protocol.py",
    "tests/companion/test_capture_stamps.py",
    "tests/companion/test_cli.py",
    "tests/companion/test_conformance.py",
    "tests/companion/test_control.py",
    "tests/companion/test_device_config.py",
    "tests/companion/test_doctor.py",
    "tests/companion/test_egomotion.py",
    "tests/companion/test_failsafes.py",
    "tests/companion/test_field_files.py",
    "tests/companion/test_flightlog.py",
    "tests/companion/test_forecast_guard.py",
    "tests/companion/test_fuzz.py",
    "tests/companion/test_geofence.py",
    "tests/companion/test_live_cameras.py",
    "tests/companion/test_gt_noise_companion.py",
    "tests/companion/test_pipeline.py",
    "tests/companion/test_reacquire.py",
    "tests/companion/test_search_steer.py",
    "tests/companion/test_reliability.py",
    "tests/companion/test_serial_link.py",
    "tests/companion/test_signing.py",
    "tests/companion/test_sources.py",
    "tests/companion/test_target_state.py",
    "tests/companion/test_timesync.py",
    "tests/companion/test_vehicle_link.py",
    "tests/companion/test_vehicle_sources.py",
    "tests/companion/test_wire.py",
)

#: tests in those files left out on 3.8 (node-id patterns: why): most need more than the onboard install
LEFT_OUT = {
    "tests/companion/test_box_gate.py::test_siamrpn_put_back_on_a_box_tracks_at_that_scale_again": "torch",
    "tests/pvtpp/predictors/test_constant_velocity.py::*kf-learned*": "torch (the learned KF's .pt)",
    "tests/pvtpp/predictors/test_constant_velocity.py::test_joint_predictor_warm_started_from_pm_*": "torch",
    "tests/pvtpp/predictors/test_constant_velocity.py::test_shipped_*_real_tracker_features": "torch",
    "tests/pvtpp/predictors/test_kalman.py::test_learned_kf_loads_its_noise_and_rejects_bad_files": "torch",
    "tests/pvtpp/predictors/test_kalman.py::test_the_module_docs_name_only_what_exists": "torch",
    "tests/pvtpp/predictors/test_numpy_weights.py::test_the_shipped_npz_is_current_*": "torch",
    "tests/pvtpp/predictors/test_numpy_weights.py::test_a_stale_or_foreign_npz_is_refused": "torch",
    "tests/pvtpp/predictors/test_onnx_predictors.py::test_the_reference_outputs_are_*": "torch",
    "tests/pvtpp/predictors/test_onnx_predictors.py::test_onnx_forecasts_equal_the_torch_*": "torch",
    "tests/pvtpp/predictors/test_onnx_predictors.py::test_pvtpp_predictor_export_writes_*": "torch",
    "tests/companion/test_conformance.py::test_zenoh_source_conforms": "zenoh",
    "tests/companion/test_conformance.py::test_pymavlink_link_conforms_against_the_simulator": "flight_sim",
    "tests/companion/test_conformance.py::test_mavsdk_link_conforms_against_a_fake_autopilot": "mavsdk",
    "tests/companion/test_doctor.py::test_every_check_passes_against_flight_sim_*": "flight_sim, zenoh",
    "tests/companion/test_doctor.py::test_the_runtime_check_knows_a_torch_siamrpn_tracker_*": "torch",
    "tests/companion/test_flightlog.py::test_cle_cli_summary_and_plot": "matplotlib",
    "tests/companion/test_flightlog.py::test_cle_cli_old_output_flags_still_work_and_warn": "matplotlib",
    "tests/companion/test_flightlog.py::test_pvtpp_bench_eval_scores_a_flight": "tqdm (pvtpp bench)",
    "tests/companion/test_serial_link.py::test_a_missing_device_is_one_line_naming_it": "mavsdk",
    "tests/companion/test_serial_link.py::test_a_flight_over_a_serial_cable_at_921600": "flight_sim",
    "tests/companion/test_serial_link.py::test_the_mavsdk_backend_flies_over_the_same_cable": "mavsdk",
    "tests/companion/test_signing.py::test_a_signed_companion_and_a_signed_sim_*": "flight_sim",
    "tests/companion/test_sources.py::test_zenoh_*": "zenoh",
    "tests/companion/test_timesync.py::test_the_companion_syncs_with_flight_sim_over_loopback": "the simulator",
    "tests/companion/test_wire.py::test_a_connecting_side_retries_quickly": "zenoh",
    "tests/companion/test_wire.py::test_a_side_that_opens_before_its_peer_need_not_wait_for_it": "zenoh",
}

_SELECTED = frozenset(ROOT / f for f in ONBOARD_FILES)


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    path = collection_path.resolve()
    if _inside(path, HERE) or path in _SELECTED:
        return None
    if (path.is_dir() and any(_inside(f, path) for f in _SELECTED)) or _inside(HERE, path):
        return None
    return True


@pytest.hookimpl(tryfirst=True)  # before -m / -k: every listed test is seen
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    missing = [f for f in ONBOARD_FILES if not (ROOT / f).is_file()]
    if missing:
        raise pytest.UsageError(f"tests/onboard/selection.py lists missing files: {', '.join(missing)}")
    keep, drop, matched = [], [], set()
    for item in items:
        hits = [p for p in LEFT_OUT if fnmatch.fnmatchcase(item.nodeid, p)]
        matched.update(hits)
        (drop if hits else keep).append(item)
    stale = sorted(set(LEFT_OUT) - matched)
    if stale and {Path(item.path).resolve() for item in items} >= _SELECTED:  # the whole selection
        raise pytest.UsageError(f"tests/onboard/selection.py: no test matches {', '.join(stale)}")
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
