"""`mission compare --jobs 2` flies real lockstep flights at the same time, each in its own port
block and folder, with the same summaries and flight-log records as one after the other."""

import json

import pytest

from missions.compare import FlyRun, compare
from missions.demo import library_spec_path
from missions.launch import RunnerOptions, RunnerPorts
from missions.spec import load_spec, validate_spec

pytestmark = pytest.mark.slow

PREDICTORS = ["none", "pvtpp-m"]


def _fly_grid(out, jobs, base):
    path = library_spec_path("follow-car")
    spec = validate_spec(load_spec(path, ["duration_s=2"]), str(path))
    opts = RunnerOptions(ports=RunnerPorts.block(base, base + 5), wait_landed=False)
    rows = compare(spec, PREDICTORS, out, run_fn=FlyRun(opts), jobs=jobs)
    assert [r["failure"] for r in rows] == ["", ""]
    return {r["predictor"]: out / f"{r['predictor']}@{r['latency']}" for r in rows}


def test_two_flights_in_parallel_match_the_serial_ones(tmp_path):
    para = _fly_grid(tmp_path / "jobs2", 2, 14900)
    serial = _fly_grid(tmp_path / "jobs1", 1, 14940)
    assert (tmp_path / "jobs2" / "comparison.csv").read_text() == (
        tmp_path / "jobs1" / "comparison.csv"
    ).read_text()
    for p in PREDICTORS:
        a = json.loads((para[p] / "summary.json").read_text())
        b = json.loads((serial[p] / "summary.json").read_text())
        assert a == b and a["lockstep_sync_fallbacks"] == 0
        log_a = (para[p] / "flight_log.jsonl").read_text().splitlines()[1:]
        log_b = (serial[p] / "flight_log.jsonl").read_text().splitlines()[1:]
        assert len(log_a) > 30 and log_a == log_b
    # each run had its own ports
    ports = {json.dumps(json.loads((d / "run.json").read_text())["ports"]) for d in para.values()}
    assert len(ports) == 2
