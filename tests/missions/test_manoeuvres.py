"""Issue 18: the manoeuvre mission library (``missions/library/manoeuvre-*.yaml``).

Every mission validates, its scene builds as the simulator builds it, its manoeuvre happens inside
the 8 s follow that docs/missions.md flies, and its geofence holds the whole flight; one turn is
flown in lockstep with the noise-free ``gt-noise`` oracle and keeps the target.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import missions
from flight_sim.scene.scenarios import Scenario
from flight_sim.scene.targets import Trajectory
from flight_sim.serve_config import load_scenario
from missions.launch import GROUND_TRUTH, RunnerOptions, RunnerPorts
from missions.records import read_truth
from missions.recovery import run_wrong_object
from missions.runner import run_mission
from missions.spec import MissionSpec, load_spec, validate_spec
from pvtpp.records.flightlog import read_flight_log

LIBRARY_DIR = Path(missions.__file__).parent / "library"
MANOEUVRES = sorted(LIBRARY_DIR.glob("manoeuvre-*.yaml"))
ACQUIRE_S = 1.0  # the acquisition frame (frame 30): the follow phase starts here
FLOWN_S = 8.0  # the follow the docs' table flies
COMPANION_GEOFENCE_M = 150.0  # the companion's default when a mission sets none


def _scene(spec: MissionSpec, tmp_path: Path) -> Scenario:
    """The scenario as `flight-sim serve` builds it (the mission's target override applied)."""
    override = None
    if spec.target.path is not None:
        override = tmp_path / f"{spec.name}.json"
        override.write_text(json.dumps({"target": {"path": spec.target.path}}))
    return load_scenario(spec.scenario, None if override is None else str(override))


def _window(traj: Trajectory, t0_s: float, t1_s: float, dt_s: float = 0.05):
    ts = np.arange(t0_s, t1_s + 1e-9, dt_s)
    states = [traj.state(float(t)) for t in ts]
    heading = np.unwrap(np.radians([s.heading_deg for s in states]))
    turned_deg = float(np.degrees(np.sum(np.abs(np.diff(heading)))))
    speeds = np.array([s.speed_m_s for s in states])
    pos = np.array([s.position_ned_m[:2] for s in states])
    return ts, turned_deg, speeds, pos


def test_the_library_has_the_issues_manoeuvres_and_each_validates(tmp_path):
    names = {p.stem for p in MANOEUVRES}
    assert names >= {
        "manoeuvre-turn90",
        "manoeuvre-zigzag",
        "manoeuvre-loop",
        "manoeuvre-uturn",
        "manoeuvre-brake",
        "manoeuvre-sbend",
        "manoeuvre-overtake",
        "manoeuvre-trees",
        "manoeuvre-person-run",
    }
    for p in MANOEUVRES:
        spec = validate_spec(load_spec(p), str(p))
        assert spec.name == p.stem and spec.clock == "lockstep"
        sc = _scene(spec, tmp_path)
        assert sc.target.path.duration_s >= spec.duration_s
        traj = Trajectory(sc.target.path)
        for d in sc.distractors:
            Trajectory(d.path)
        # the geofence (around the start) holds the target, plus the stand-off, for the whole flight
        home = np.asarray(sc.vehicle_start_ned_m[:2])
        _, _, _, pos = _window(traj, 0.0, ACQUIRE_S + spec.duration_s)
        reach_m = float(np.max(np.hypot(*(pos - home).T))) + spec.control.standoff_m
        fence = spec.control.geofence_radius_m or COMPANION_GEOFENCE_M
        assert reach_m < fence, (p.stem, reach_m, fence)


def _load(name: str, tmp_path: Path) -> tuple[MissionSpec, Scenario, Trajectory]:
    spec = load_spec(LIBRARY_DIR / f"{name}.yaml")
    sc = _scene(spec, tmp_path)
    return spec, sc, Trajectory(sc.target.path)


@pytest.mark.parametrize(
    ("name", "min_turn_deg", "min_top_speed_m_s"),
    [
        ("manoeuvre-turn90", 85.0, 9.5),
        ("manoeuvre-zigzag", 130.0, 8.5),
        ("manoeuvre-loop", 180.0, 6.5),
        ("manoeuvre-uturn", 175.0, 7.5),
        ("manoeuvre-sbend", 90.0, 13.5),
        ("manoeuvre-person-run", 85.0, 3.8),
    ],
)
def test_the_turn_happens_in_the_flown_follow(name, min_turn_deg, min_top_speed_m_s, tmp_path):
    _, _, traj = _load(name, tmp_path)
    _, turned_deg, speeds, _ = _window(traj, ACQUIRE_S, ACQUIRE_S + FLOWN_S)
    assert turned_deg >= min_turn_deg and speeds.max() >= min_top_speed_m_s


def test_the_loop_goes_all_the_way_round_and_the_brake_stops(tmp_path):
    spec, _, loop = _load("manoeuvre-loop", tmp_path)
    assert _window(loop, 0.0, ACQUIRE_S + spec.duration_s)[1] >= 355.0
    _, _, brake = _load("manoeuvre-brake", tmp_path)
    ts, _, v, _ = _window(brake, ACQUIRE_S, ACQUIRE_S + FLOWN_S)
    top = int(np.argmax(v))
    assert v[top] >= 11.5 and v[top:].min() == 0.0
    stop = top + int(np.argmax(v[top:] == 0.0))
    assert (v[top] - v[stop]) / (ts[stop] - ts[top]) > 5.0  # hard braking, not a roll-out


def test_the_look_alikes_overtake_cross_and_meet_the_target_under_the_trees(tmp_path):
    _, sc, traj = _load("manoeuvre-overtake", tmp_path)
    _, _, _, pos = _window(traj, ACQUIRE_S, ACQUIRE_S + FLOWN_S)
    overtaker, crosser = (
        _window(Trajectory(d.path), ACQUIRE_S, ACQUIRE_S + FLOWN_S)[3] for d in sc.distractors
    )
    ahead = overtaker[:, 0] - pos[:, 0]
    assert ahead[0] < 0.0 < ahead[-1]  # behind at acquisition, ahead by the end
    assert np.min(np.abs(overtaker[ahead > 0, 1] - pos[ahead > 0, 1])) < 0.5  # cuts into the lane
    assert crosser[0, 1] < pos[0, 1] < crosser[-1, 1]  # crosses the road ahead
    assert np.all(crosser[:, 0] > pos[:, 0])
    _, sc, traj = _load("manoeuvre-trees", tmp_path)
    _, _, _, pos = _window(traj, ACQUIRE_S, ACQUIRE_S + FLOWN_S)
    trees = [o for o in sc.occluders if o.kind == "tree"]
    under = [any(math.hypot(n - o.north_m, e - o.east_m) < o.length_m / 2 for o in trees) for n, e in pos]
    assert sum(under) > 20  # frames of 50 ms under a canopy
    for d in sc.distractors:
        dpos = _window(Trajectory(d.path), ACQUIRE_S, ACQUIRE_S + FLOWN_S)[3]
        assert np.min(np.hypot(*(dpos - pos).T)) < 6.0  # a look-alike right beside it


def test_the_car_stops_under_the_canopy_longer_than_the_coast_limit_and_drives_on(tmp_path):
    """manoeuvre-canopy-stop: hidden under one tree for more than the companion's coast limit
    (``safety.coast_s``, 2 s: the track is lost) inside the flown follow, then out again."""
    from companion.safety import SafetyConfig

    spec, sc, traj = _load("manoeuvre-canopy-stop", tmp_path)
    assert not sc.distractors  # no look-alike: a re-acquired track can only be the target
    (tree,) = sc.occluders
    ts, _, v, pos = _window(traj, ACQUIRE_S, ACQUIRE_S + spec.duration_s)
    under = np.array(
        [
            abs(e - tree.east_m) < tree.length_m / 2 and abs(n - tree.north_m) < tree.width_m / 2
            for n, e in pos
        ]
    )
    first = int(np.argmax(under))
    hidden_s = float(np.sum(under)) * 0.05
    assert ts[first] < ACQUIRE_S + FLOWN_S and hidden_s > SafetyConfig().coast_s + 2.0
    stopped = under & (v == 0.0)
    assert stopped.sum() * 0.05 >= 4.5  # it stands under the canopy, not only drives through
    last = len(under) - 1 - int(np.argmax(under[::-1]))
    assert last < len(under) - 20 and v[last + 1 :].max() > 3.0  # out again, driving, > 1 s before the end


def _fly_and_keep(spec: MissionSpec, out: Path, port_base: int, zenoh_port: int) -> dict:
    """Fly ``spec`` in lockstep; it must end without failure, the target in view the whole follow,
    no lost event and no wrong-object frame. Returns the summary."""
    opts = RunnerOptions(ports=RunnerPorts.block(port_base, zenoh_port), land_timeout_sim_s=1.0)
    res = run_mission(spec, out, opts)
    s = res.summary
    assert res.exit_code == 0 and s["failure"] is None, (res.failure, s.get("failure"))
    assert s["target_in_view_ratio"] == 1.0 and s["lost_events"] == 0
    assert run_wrong_object(out, s).frames == 0
    return s


def test_a_turn_flown_with_the_oracle_keeps_the_target(tmp_path):
    """90 degrees at 10 m/s, 4 s of follow (the turn from ~3.5 s), lockstep, 45 ms, pvtpp-m."""
    path = LIBRARY_DIR / "manoeuvre-turn90.yaml"
    sets = [
        "duration_s=4",
        "tracker.name=gt-noise",
        "tracker.config={center_noise: 0, size_noise: 0, drift: 0}",
    ]
    s = _fly_and_keep(validate_spec(load_spec(path, sets), str(path)), tmp_path, 14960, 17699)
    truth = [t for t in read_truth(tmp_path / GROUND_TRUTH) if t.frame_index >= s["frames"]["eval_first"]]
    ne = np.array([t.target_ned_m[:2] for t in truth])
    heading = np.degrees(np.unwrap(np.arctan2(*np.diff(ne[::10], axis=0).T[::-1])))
    assert np.ptp(heading) > 45.0  # the flight did take the corner


def test_the_default_tracker_keeps_the_car_through_the_u_turn_with_pvtpp_m(tmp_path):
    """The library's U-turn as it ships (the default tracker, ~45 ms, pvtpp-m), 8 s of follow. With
    the init frame's exemplar (``siamrpn-tiny-v1``) the car turning its side to the camera scores
    0.3-0.7, the box jumps to the background at ~8 s and the flight ends off the car (mean CLE
    31.98 px, one lost event, 0.93 s on a wrong object); the updated exemplar keeps it (5.21 px
    with ten confident frames a blend, 5.14 with the shipped five)."""
    path = LIBRARY_DIR / "manoeuvre-uturn.yaml"
    spec = validate_spec(load_spec(path, [f"duration_s={FLOWN_S}"]), str(path))
    assert spec.tracker.name == "siamrpn-tiny-adaptive-v1" and spec.predictor.name == "pvtpp-m"
    assert _fly_and_keep(spec, tmp_path, 14965, 17698)["cle_mean_px"] < 8.0


def test_the_person_mission_tracks_the_runner_with_v2s_weights(tmp_path):
    """The library's person-run as it ships, 6 s of follow (standing, the left turn and the run).
    v1's weights score a person 0.02-0.06, below ``tracking.min_score``, and the mission fails with
    ``tracking-never-started``; the person missions name ``siamrpn-tiny-adaptive-v2``."""
    path = LIBRARY_DIR / "manoeuvre-person-run.yaml"
    spec = validate_spec(load_spec(path, ["duration_s=6"]), str(path))
    assert spec.tracker.name == "siamrpn-tiny-adaptive-v2" and spec.predictor.name == "pvtpp-m"
    person = LIBRARY_DIR / "follow-person.yaml"
    assert validate_spec(load_spec(person), str(person)).tracker == spec.tracker
    assert _fly_and_keep(spec, tmp_path, 14975, 17697)["cle_mean_px"] < 8.0


def test_five_confident_frames_keep_the_overtaken_car_without_a_predictor_at_71_ms(tmp_path):
    """The library's overtake at ~71 ms with no predictor, 6 s of follow (the red look-alike passes
    and cuts in ~4.5 s in). With the first setting flown (an update after ten confident frames) the
    track goes to the look-alike at ~5.3 s (45.97 px, one lost event, 1.57 s on a wrong object);
    the shipped five frames keep the car (9.42 px)."""
    path = LIBRARY_DIR / "manoeuvre-overtake.yaml"
    sets = ["duration_s=6", "predictor.name=none", "latency.profile=xavier-siammask-v1"]
    spec = validate_spec(load_spec(path, sets), str(path))
    assert spec.tracker.name == "siamrpn-tiny-adaptive-v1" and spec.tracker.config is None
    assert _fly_and_keep(spec, tmp_path, 14980, 17696)["cle_mean_px"] < 15.0


def test_pvtpp_m_keeps_the_turning_car_at_166_ms(tmp_path):
    """The library's 90-degree turn at ~166 ms with ``pvtpp-m``, 8 s of follow. In the turn the tiny
    network scores the car's side 0.19-0.28 with its box on the car; under the companion's former
    ``tracking.min_score`` 0.2 those boxes were no observations, the forecast coasted off the car
    and the flight had a lost event (13.17 px); the shipped 0.15 keeps it (6.76 px). The controller's
    targets past P_M's 12-frame horizon are continued from its farthest forecast
    (``tracking.past_horizon``): answered with the stale tracker box instead, the camera trailed the
    car, its median distance from the image centre 34.7 px (14.1 with it; ``kf`` 12.9; 15.3 with the
    search centred on the forecast, ``tracking.search_hint: forecast``)."""
    path = LIBRARY_DIR / "manoeuvre-turn90.yaml"
    sets = [f"duration_s={FLOWN_S}", "latency.profile=xavier-siamrpn-r50-v1"]
    spec = validate_spec(load_spec(path, sets), str(path))
    assert spec.predictor.name == "pvtpp-m"
    assert _fly_and_keep(spec, tmp_path, 14985, 17695)["cle_mean_px"] < 10.0
    w, h = read_truth(tmp_path / GROUND_TRUTH)[0].image_wh_px
    off = [
        math.hypot(g[0] + g[2] / 2 - w / 2, g[1] + g[3] / 2 - h / 2)
        for g in (r.gt_pred_xywh for r in read_flight_log(tmp_path / "flight_log.jsonl").records)
        if g is not None
    ]
    assert len(off) > 30 and float(np.median(off)) < 22.0


def test_the_search_centred_on_the_forecast_keeps_the_loop_at_166_ms(tmp_path):
    """The library's loop at ~166 ms with ``pvtpp-m``, 8 s of follow. With the search centred on the
    tracker's last box (``tracking.search_hint: pre-forecast``, the former default) the tracker left
    the turning car at the loop's last corner, ~5.4 s in, for the ground beside it (52.98 px, in
    view 0.76, one lost event, 1.70 s on a wrong object); centred where P_M forecasts the car in
    the frame (the default ``forecast``) it keeps it (8.30 px; 7.71 with P_M given the kf filter's
    boxes, the default since)."""
    path = LIBRARY_DIR / "manoeuvre-loop.yaml"
    sets = [f"duration_s={FLOWN_S}", "latency.profile=xavier-siamrpn-r50-v1"]
    spec = validate_spec(load_spec(path, sets), str(path))
    assert spec.predictor.name == "pvtpp-m"
    assert _fly_and_keep(spec, tmp_path, 14995, 17694)["cle_mean_px"] < 12.0


def test_the_loop_as_it_ships_is_kept_past_half_a_turn_with_pvtpp_m(tmp_path):
    """The library's loop as it ships (20 s of follow, ~45 ms, pvtpp-m): the car goes 344 degrees
    round the track's first optical axis, past half a turn at ~10.3 s. Written wrapped to
    [-pi, pi), the stabilised boxes P_M is fed jumped back a full turn there (~1,740 px) and the
    flight lost the car once (11.97 px); continuous along the track it is kept (5.07 px)."""
    path = LIBRARY_DIR / "manoeuvre-loop.yaml"
    spec = validate_spec(load_spec(path, []), str(path))
    assert spec.predictor.name == "pvtpp-m" and spec.duration_s == 20
    assert spec.latency_spec.profile == "xavier-siamrpn-mobile-v1"
    s = _fly_and_keep(spec, tmp_path, 15005, 17692)
    assert s["cle_mean_px"] < 8.0
    truth = [t for t in read_truth(tmp_path / GROUND_TRUTH) if t.frame_index >= s["frames"]["eval_first"]]
    ray = np.array([np.subtract(t.target_ned_m, t.vehicle_ned_m)[:2] for t in truth])
    bearing = np.degrees(np.unwrap(np.arctan2(ray[:, 1], ray[:, 0])))
    assert np.ptp(bearing) > 270.0  # the flight did go past half a turn
