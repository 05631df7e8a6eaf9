"""One vocabulary across the tools (issue 17, finding 9): ``--predictor`` repeated or
comma-separated (``--predictors`` still works, with a warning), ``--print-config`` for the
config-driven commands, and where a comparison's report is."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from flight_sim.cli import main as sim_main
from missions.cli import main as mission_main

SPEC = "missions/library/follow-car.yaml"


@pytest.fixture
def fake_compare(monkeypatch):
    """``missions.compare.compare`` replaced: records its arguments and writes the report files."""
    import missions.compare as cmp

    seen: dict = {}

    def fake(spec, predictors, out_dir, latencies=(), run_fn=None, *, jobs=1, zero_latency=False):
        seen.update(spec=spec, predictors=list(predictors), zero=zero_latency)
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        for name in ("comparison.md", "recovery.md"):
            (out / name).write_text(f"# {name}\n")
        return [{"predictor": p, "failure": "", "cle_mean_px": None} for p in predictors]

    monkeypatch.setattr(cmp, "compare", fake)
    return seen


def test_compare_takes_predictor_repeated_or_comma_separated(tmp_path, fake_compare, capsys):
    argv = ["compare", SPEC, "--predictor", "none,kf", "--predictor", "pvtpp-m", "--out", str(tmp_path)]
    assert mission_main(argv) == 0
    assert fake_compare["predictors"] == ["none", "kf", "pvtpp-m"]
    out = capsys.readouterr().out
    assert f"report: {tmp_path.resolve()}/" in out and "comparison.png" in out


def test_compare_old_predictors_flag_warns(tmp_path, fake_compare, capsys):
    assert mission_main(["compare", SPEC, "--predictors", "none,kf", "--out", str(tmp_path)]) == 0
    assert fake_compare["predictors"] == ["none", "kf"]
    assert "--predictors is deprecated, use --predictor" in capsys.readouterr().err


def test_compare_without_a_predictor_is_one_line_and_exit_2(tmp_path, fake_compare, capsys):
    assert mission_main(["compare", SPEC, "--out", str(tmp_path)]) == 2
    assert "--predictor is required" in capsys.readouterr().err


def test_demo_takes_predictor_and_prints_its_report(tmp_path, fake_compare, monkeypatch, capsys):
    import missions.demo as demo
    import missions.recovery as rec

    monkeypatch.setattr(demo, "_tracker_usable", lambda name: None)
    monkeypatch.setattr(rec, "read_recovery", lambda out: [])
    assert mission_main(["demo", "--predictor", "kf", "--predictor", "none", "--out", str(tmp_path)]) == 0
    assert fake_compare["predictors"] == ["kf", "none"]
    assert f"report: {tmp_path.resolve()}/" in capsys.readouterr().out
    assert mission_main(["demo", "--out", str(tmp_path)]) == 0
    assert fake_compare["predictors"] == ["none", "pvtpp-m"]


def _yaml(capsys):
    return yaml.safe_load(capsys.readouterr().out)


def test_mission_run_print_config_prints_the_resolved_spec(capsys):
    assert (
        mission_main(["run", SPEC, "--set", "duration_s=3", "--set", "predictor.name=kf", "--print-config"])
        == 0
    )
    spec = _yaml(capsys)
    assert spec["duration_s"] == 3.0 and spec["predictor"]["name"] == "kf" and spec["name"] == "follow-car"


def test_mission_compare_and_demo_print_config_list_the_runs(capsys):
    argv = ["compare", SPEC, "--predictor", "none,pvtpp-m", "--latency", "45ms", "--print-config"]
    assert mission_main(argv) == 0
    cfg = _yaml(capsys)
    assert cfg["runs"] == ["none@45ms", "pvtpp-m@45ms", "none@0ms"]
    assert cfg["mission"]["name"] == "follow-car"
    assert mission_main(["demo", "--duration", "4", "--no-zero-latency", "--print-config"]) == 0
    cfg = _yaml(capsys)
    assert cfg["mission"]["duration_s"] == 4.0 and len(cfg["runs"]) == 2


def test_mission_sweep_print_config_lists_every_mission_and_run(capsys):
    argv = ["sweep", "--specs", "missions/library/follow-car*.yaml", "--predictor", "none", "--print-config"]
    assert mission_main([*argv, "--set", "duration_s=5"]) == 0
    cfg = _yaml(capsys)
    assert len(cfg["missions"]) >= 2 and {m["duration_s"] for m in cfg["missions"]} == {5.0}
    assert len(cfg["runs"]) == len(cfg["missions"]) and cfg["runs"][0].endswith(
        "/none@" + cfg["runs"][0].split("@")[1]
    )


def test_flight_sim_serve_print_config_round_trips(tmp_path, capsys):
    assert sim_main(["serve", "--lockstep", "--seed", "5", "--set", "control_hz=25", "--print-config"]) == 0
    text = capsys.readouterr().out
    cfg = yaml.safe_load(text)
    assert (cfg["mode"], cfg["seed"], cfg["control_hz"]) == ("lockstep", 5, 25)
    path = tmp_path / "serve.yaml"
    path.write_text(text)
    assert sim_main(["serve", "--config", str(path), "--print-config"]) == 0
    assert capsys.readouterr().out == text
