"""Issue 18: a mission flies the ``gt-noise`` oracle in closed loop (real `flight-sim serve` and
`companion run`, lockstep), and a mission whose tracker never gives a valid box is a failed one."""

from __future__ import annotations

import json

import pytest

from missions.demo import library_spec_path
from missions.launch import RunnerOptions, RunnerPorts, companion_config
from missions.records import read_flight
from missions.runner import run_mission
from missions.spec import load_spec, spec_to_dict, validate_spec
from missions.summary import TRACKING_NEVER_STARTED, tracking_failure
from pvtpp.config import ConfigError
from pvtpp.records.flightlog import FlightRecord

FOLLOW_S = 3.0
EXACT = "tracker.config={center_noise: 0, size_noise: 0, drift: 0}"


def _spec(*overrides: str):
    path = library_spec_path("follow-car")
    sets = [f"duration_s={FOLLOW_S}", "tracker.name=gt-noise", "predictor.name=none", *overrides]
    return validate_spec(load_spec(path, sets), str(path))


def _fly(tmp_path_factory, name: str, i: int, *overrides: str):
    out = tmp_path_factory.mktemp(name)
    opts = RunnerOptions(ports=RunnerPorts.block(14930 + 5 * i, 17691 + i), land_timeout_sim_s=1.0)
    return run_mission(_spec(*overrides), out, opts), out


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    return {
        "a": _fly(tmp_path_factory, "a", 0, EXACT),
        "b": _fly(tmp_path_factory, "b", 1, EXACT),
        # every frame a dropout: the tracker never gives a valid box
        "blind": _fly(tmp_path_factory, "blind", 2, "tracker.config={dropout_prob: 1.0}"),
    }


def test_a_gt_noise_mission_tracks_the_target(flights):
    res, out = flights["a"]
    assert res.exit_code == 0, (res.failure, (out / "companion.log").read_text()[-2000:])
    s = res.summary
    assert s["failure"] is None and s["tracker"] == "gt-noise" and s["target_in_view_ratio"] == 1.0
    recs, _ = read_flight(out / "flight_log.jsonl")
    follow = [r for r in recs if r.frame_index >= s["frames"]["eval_first"]]
    assert len(follow) > 50  # ~90 frames followed, one result per ~45 ms
    # without noise the oracle's box is its frame's truth (the old companion: score 0, COASTING, LOST)
    assert all(r.valid and r.status == "ACTIVE" and r.score == 1.0 for r in follow)
    assert max(r.cle_px for r in follow) < 0.01
    # the mission's CLE is then the 45 ms latency alone (6.4 px measured over 4 s; the old companion's
    # gt-noise, without ground truth, held the init box: 104 px over a 4 s follow)
    assert s["cle_mean_px"] < 10.0 and s["dp20"] > 0.95 and s["lost_events"] == 0


def test_two_gt_noise_runs_are_bit_identical(flights):
    (ra, a), (rb, b) = flights["a"], flights["b"]
    assert ra.summary == rb.summary
    la = (a / "flight_log.jsonl").read_text().splitlines()[1:]  # the header names its own paths
    lb = (b / "flight_log.jsonl").read_text().splitlines()[1:]
    assert la == lb and len(la) > 50


def test_a_mission_whose_tracker_never_gives_a_valid_box_fails(flights):
    res, out = flights["blind"]
    assert res.exit_code == 1
    f = res.summary["failure"]
    assert f["kind"] == TRACKING_NEVER_STARTED and f["phase"] == "follow"
    assert f["message"].startswith("tracking never started: no valid tracker box in the follow phase")
    assert f["reasons"] == {"low_score": f["reasons"]["low_score"]} and f["reasons"]["low_score"] > 0
    assert json.loads((out / "summary.json").read_text())["failure"] == f
    assert json.loads((out / "run.json").read_text())["exit_code"] == 1


def _rec(frame: int, valid: bool, reason: str = "") -> FlightRecord:
    t = frame / 30.0
    return FlightRecord(frame, t, t, t + 0.045, [1.0, 1.0, 2.0, 2.0], 0.9, "ACTIVE", valid, reason)


def test_tracking_failure_looks_at_the_follow_phase_only():
    recs = [_rec(5, True), _rec(12, False, "low_score"), _rec(13, False, "out_of_view")]
    f = tracking_failure(recs, (10, 20))
    assert f is not None and f["kind"] == TRACKING_NEVER_STARTED
    assert f["reasons"] == {"low_score": 1, "out_of_view": 1}
    assert tracking_failure([*recs, _rec(20, True)], (10, 20)) is None
    assert tracking_failure([], (10, 20))["message"].startswith("tracking never started")
    assert tracking_failure([], None) is None  # nothing followed: another failure says why


def test_the_tracker_config_is_checked_and_reaches_the_companion(tmp_path):
    spec = _spec("tracker.config={center_noise: 0.05, dropout_prob: 0.1}")
    cfg = companion_config(spec, RunnerPorts(), tmp_path)
    assert cfg["tracking"]["tracker_config"] == {"center_noise": 0.05, "dropout_prob": 0.1}
    with pytest.raises(ConfigError, match=r"tracker.config.noise': unknown key"):
        _spec("tracker.config={noise: 1}")
    with pytest.raises(ConfigError, match=r"dropout_prob"):
        _spec("tracker.config={dropout_prob: 2}")
    with pytest.raises(ConfigError, match="takes no config"):
        _spec("tracker.name=opencv-mil-v1", "tracker.config={seed: 1}")
    assert spec_to_dict(spec)["tracker"]["config"] == {"center_noise": 0.05, "dropout_prob": 0.1}
    assert "config" not in spec_to_dict(_spec())["tracker"]


def test_companion_cle_on_the_mission_folder_gives_the_summary_numbers(flights, tmp_path, capsys):
    """Issue 17: one flight, one number: ``companion cle`` reads the mission's own ground_truth.jsonl
    and scores the summary's follow phase with its pairing, to the last digit."""
    from companion.cli import main as companion_main

    _, out = flights["a"]
    s = json.loads((out / "summary.json").read_text())
    for argv in (
        ["cle", "--mission", str(out)],
        ["cle", "--log", str(out / "flight_log.jsonl"), "--gt", str(out / "ground_truth.jsonl")],
    ):
        got = tmp_path / "cle.json"
        assert companion_main([*argv, "--out", str(got)]) == 0
        c = json.loads(got.read_text())
        assert (c["eval_first"], c["eval_last"]) == (s["frames"]["eval_first"], s["frames"]["eval_last"])
        assert (c["evaluated"], c["in_view"]) == (s["frames"]["evaluated"], s["frames"]["in_view"])
        for key in ("cle_mean_px", "cle_median_px", "dp20", "auc"):
            assert c[key] == s[key], key
    assert "follow phase of" in capsys.readouterr().out
