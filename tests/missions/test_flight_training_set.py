"""benchmarks/flight_training_set.py: the training flights are valid missions, none of them an
evaluation mission, and each run's camera.json reads back as the scenario camera's intrinsics."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from benchmarks.flight_training_set import SCENARIO, camera_json, training_flights
from missions.spec import load_spec, validate_spec
from pvtpp.records.mission import read_camera

LIBRARY = Path(__file__).resolve().parents[2] / "missions" / "library"


def test_training_flights_are_valid_missions_and_not_the_evaluation_ones(tmp_path: Path) -> None:
    flights = training_flights(24)
    assert len({f.seed for f in flights}) == 24
    assert {f.tracker for f in flights} == {"gt-noise", "siamrpn-tiny-v1", "siamrpn-tiny-v2"}
    assert len({f.latency_profile for f in flights}) == 3
    eval_seeds = {yaml.safe_load(p.read_text())["seed"] for p in LIBRARY.glob("*.yaml")}
    assert not eval_seeds & {f.seed for f in flights}
    for f in flights[:4]:
        path = tmp_path / f"{f.name}.yaml"
        path.write_text(yaml.safe_dump(f.spec(20.0)))
        spec = validate_spec(load_spec(path), str(path))
        assert spec.target is not None and spec.target.path["type"] == "random"
        assert spec.target.path["seed"] == f.seed
    # the same seeds give the same flights
    assert training_flights(3) == flights[:3]


def test_camera_json_reads_back(tmp_path: Path) -> None:
    (tmp_path / "camera.json").write_text(json.dumps(camera_json(SCENARIO)))
    cam = read_camera(tmp_path / "camera.json")
    # follow-car-v1: 640 x 480 through an 80 degree lens
    assert (cam.cx_px, cam.cy_px) == (320.0, 240.0)
    assert abs(cam.fx_px - 320.0 / 0.8390996311772799) < 1e-9 and cam.fy_px == cam.fx_px
