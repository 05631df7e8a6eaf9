import json
from pathlib import Path

import pytest

import missions
from missions.spec import load_spec, validate_spec
from pvtpp.registries import LATENCY_PROFILES

LIBRARY_DIR = Path(missions.__file__).parent / "library"
LIBRARY = sorted(LIBRARY_DIR.glob("*.yaml"))


def test_library_covers_the_issue_and_validates():
    names = {p.stem for p in LIBRARY}
    for want in (
        "follow-car",
        "follow-car-scurve",
        "follow-car-uturn",
        "follow-car-stopgo",
        "follow-person",
        "follow-car-occlusion",
    ):
        assert want in names
    specs = [validate_spec(load_spec(p), str(p)) for p in LIBRARY]
    assert len({s.name for s in specs}) == len(specs)
    for s in specs:
        assert LATENCY_PROFILES.resolve(s.latency_spec.profile).id.startswith("xavier-")
        assert s.clock == "lockstep"


def test_scenario_override_reaches_the_simulator(tmp_path):
    from flight_sim.cli import build_parser
    from flight_sim.serve_config import load_scenario
    from missions.launch import SCENARIO_OVERRIDE, RunnerOptions, RunnerPorts, sim_argv

    spec = validate_spec(load_spec(LIBRARY_DIR / "follow-car-waypoints.yaml"), "follow-car-waypoints")
    argv = sim_argv(spec, RunnerPorts(), tmp_path, RunnerOptions())
    assert argv[1:3] == ["-m", "flight_sim.cli"]  # the simulator's own CLI, no entry point of ours
    args = build_parser().parse_args(argv[3:])
    assert args.scenario == "follow-car-v0"
    assert args.scenario_override == str(tmp_path / SCENARIO_OVERRIDE)
    sc = load_scenario(args.scenario, args.scenario_override)
    assert [list(p) for p in sc.target.path.points_ne_m] == [list(p) for p in spec.target.path["points_ne_m"]]
    assert sc.target.path.points_ne_m != load_scenario(args.scenario).target.path.points_ne_m
    f = tmp_path / "o.json"
    f.write_text(json.dumps({"target": {"path": {"type": "waypoints", "pointz": []}}}))
    with pytest.raises(ValueError, match="pointz"):
        load_scenario("follow-car-v0", str(f))
