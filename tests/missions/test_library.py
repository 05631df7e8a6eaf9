import json
from pathlib import Path

import pytest

import missions
from missions.spec import load_spec, validate_spec
from pvtpp.registries import LATENCY_PROFILES

LIBRARY = sorted((Path(missions.__file__).parent / "library").glob("*.yaml"))
SEEN_ARGV: list[str] = []


def main(argv):  # stands in for flight_sim.cli when missions.sim_entry is tested
    from flight_sim.scene.scenarios import get_scenario

    SEEN_ARGV[:] = list(argv)
    sc = get_scenario(argv[argv.index("--scenario") + 1])
    SEEN_ARGV.append(json.dumps([list(p) for p in sc.target.path.points_ne_m]))
    return 0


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
    from missions.sim_entry import main as entry

    f = tmp_path / "o.json"
    f.write_text(json.dumps({"target": {"path": {"type": "waypoints", "points_ne_m": [[0, 0], [50, 5]]}}}))
    rc = entry(
        [
            "--scenario-override",
            str(f),
            "--module",
            __name__,
            "serve",
            "--scenario",
            "follow-car-v0",
            "--seed",
            "3",
        ]
    )
    assert rc == 0
    assert SEEN_ARGV[:2] == ["serve", "--scenario"] and SEEN_ARGV[2] == "follow-car-v0+mission"
    assert json.loads(SEEN_ARGV[-1]) == [[0.0, 0.0], [50.0, 5.0]]
    f.write_text(json.dumps({"target": {"path": {"type": "waypoints", "pointz": []}}}))
    with pytest.raises(ValueError, match="pointz"):
        entry(["--scenario-override", str(f), "--module", __name__, "serve", "--scenario", "follow-car-v0"])
