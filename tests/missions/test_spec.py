import pytest

from missions.spec import LatencyChoice, MissionSpec, load_spec, spec_to_dict, validate_spec, with_predictor
from pvtpp.config import ConfigError, from_dict
from pvtpp.registry import Registry

GOOD = """
name: follow-car-s-curve
seed: 7
duration_s: 60
scenario: follow-car-scurve-v0
target: {path: {type: waypoints, points_ne_m: [[0, 0], [80, 0], [120, 40]], speed_m_s: 8}}
tracker: {name: siam-mobile, checkpoint: null}
latency: {profile: xavier-mobile-v0}
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25}
clock: lockstep
"""


def _write(tmp_path, text, name="m.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _registries():
    trk, pred, prof = Registry("tracker"), Registry("predictor"), Registry("latency profile")
    trk.register("siam-mobile-v0", "os:getcwd")
    for p in ("none", "kf", "pvtpp-m"):
        pred.register(p, "os:getcwd")
    prof.register("xavier-mobile-v0", "os:getcwd")
    return {"trackers": trk, "predictors": pred, "profiles": prof}


def _validate_ids(spec, scenario_check=None):
    """validate_spec against the small registries above, without the simulator's path parser."""
    return validate_spec(spec, "m.yaml", scenario_check=scenario_check, path_check=None, **_registries())


def test_issue_example_loads_with_every_field(tmp_path):
    spec = load_spec(_write(tmp_path, GOOD))
    assert spec.name == "follow-car-s-curve" and spec.seed == 7 and spec.duration_s == 60.0
    assert spec.target.path["points_ne_m"][2] == [120, 40]
    assert spec.latency_spec.profile == "xavier-mobile-v0" and not spec.latency_spec.measured
    assert spec.predictor.name == "pvtpp-m" and spec.control.standoff_m == 20.0
    assert spec.clock == "lockstep"
    # round trip through plain data gives the same spec
    assert from_dict(MissionSpec, spec_to_dict(spec)) == spec


def test_unknown_key_names_key_and_file(tmp_path):
    p = _write(tmp_path, GOOD.replace("standoff_m: 20", "standof_m: 20"))
    with pytest.raises(ConfigError) as exc:
        load_spec(p)
    msg = str(exc.value)
    assert str(p) in msg and "control.standof_m" in msg and "unknown key" in msg


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("duration_s: 60", "duration_s: -1", "duration_s"),
        ("clock: lockstep", "clock: fast", "clock"),
        ("seed: 7", "seed: seven", "seed"),
        ("latency: {profile: xavier-mobile-v0}", "latency: {profile: a, fixed_ms: 45}", "exactly one"),
        ("latency: {profile: xavier-mobile-v0}", "latency: {fixed_ms: -3}", "fixed_ms"),
    ],
)
def test_bad_values_are_rejected_with_a_clear_message(tmp_path, old, new, key):
    with pytest.raises(ConfigError, match=key):
        load_spec(_write(tmp_path, GOOD.replace(old, new)))


def test_measured_latency_forms(tmp_path):
    text = GOOD.replace("latency: {profile: xavier-mobile-v0}", "latency: measured").replace(
        "clock: lockstep", "clock: realtime"
    )
    spec = load_spec(_write(tmp_path, text))
    assert spec.latency_spec == LatencyChoice(profile="measured") and spec.latency_spec.measured
    with pytest.raises(ConfigError, match="realtime"):
        load_spec(_write(tmp_path, text.replace("clock: realtime", "clock: lockstep")))


def test_fixed_latency_and_cli_parse():
    assert LatencyChoice.parse("45ms") == LatencyChoice(fixed_ms=45.0)
    assert LatencyChoice.parse("fixed:12.5") == LatencyChoice(fixed_ms=12.5)
    assert LatencyChoice.parse("12.5ms") == LatencyChoice(fixed_ms=12.5)
    assert LatencyChoice.parse("xavier-mobile-v0") == LatencyChoice(profile="xavier-mobile-v0")
    assert LatencyChoice(fixed_ms=45).label == "45ms"


def test_validate_checks_every_id(tmp_path):
    spec = load_spec(_write(tmp_path, GOOD))
    seen = []
    ok = validate_spec(
        spec,
        "m.yaml",
        scenario_check=seen.append,
        path_check=lambda d: seen.append(d["type"]),
        **_registries(),
    )
    assert ok is spec and seen == ["follow-car-scurve-v0", "waypoints"]
    bad = with_predictor(spec, "pvtpp-x")
    with pytest.raises(ConfigError) as exc:
        _validate_ids(bad)
    assert "predictor.name" in str(exc.value) and "pvtpp-m" in str(exc.value)

    def no_such_scenario(name):
        raise KeyError(f"unknown scenario {name!r}. Known: follow-car-v0")

    with pytest.raises(ConfigError, match="scenario.*follow-car-v0"):
        _validate_ids(spec, no_such_scenario)
    with pytest.raises(ConfigError, match="latency.profile"):
        _validate_ids(load_spec(_write(tmp_path, GOOD.replace("xavier-mobile-v0", "jetson-nano"))))
    with pytest.raises(ConfigError, match="tracker.checkpoint"):
        _validate_ids(
            load_spec(_write(tmp_path, GOOD.replace("checkpoint: null", "checkpoint: /nonexistent.pt")))
        )


def test_mission_cli_starts_without_heavy_imports():
    import subprocess
    import sys

    code = (
        "import sys, missions.cli; missions.cli.build_parser();"
        "heavy = [m for m in ('torch', 'cv2', 'jsbsim', 'zenoh', 'pymavlink', 'matplotlib') if m in sys.modules];"
        "assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_validate_cli_reports_bad_field_before_anything_starts(tmp_path):
    from missions.cli import main

    p = _write(tmp_path, GOOD.replace("clock: lockstep", "clock: lockstep\nwind: 3"))
    assert main(["validate", str(p)]) == 2  # a bad input, as docs/missions.md says
    assert main(["run", str(p), "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


def test_geofence_radius_reaches_the_companion_config(tmp_path):
    from missions.launch import RunnerPorts, check_companion_config, companion_config

    spec = load_spec(
        _write(tmp_path, GOOD.replace("standoff_m: 20", "standoff_m: 20, geofence_radius_m: 400"))
    )
    cfg = companion_config(spec, RunnerPorts.block(15000, 17000), tmp_path)
    assert cfg["safety"] == {"limits": {"geofence_radius_m": 400.0}}
    check_companion_config(cfg, "test")  # the companion's own dataclasses accept it
    plain = companion_config(load_spec(_write(tmp_path, GOOD)), RunnerPorts.block(15000, 17000), tmp_path)
    assert "safety" not in plain  # the companion's conservative default stays
    with pytest.raises(ConfigError, match="geofence_radius_m"):
        load_spec(_write(tmp_path, GOOD.replace("standoff_m: 20", "standoff_m: 20, geofence_radius_m: 10")))


@pytest.mark.parametrize("value", ["1000000000", "-5", ".inf", "0"])
def test_altitude_out_of_range_is_refused(tmp_path, value):
    with pytest.raises(ConfigError, match=r"control.altitude_m must be in \[1.0, 120.0\]"):
        load_spec(_write(tmp_path, GOOD.replace("altitude_m: 25", f"altitude_m: {value}")))


@pytest.mark.parametrize("spelling", ["45ms", "fixed:45", " 45ms "])
def test_profile_takes_the_fixed_latency_syntax(tmp_path, spelling):
    from missions.launch import RunnerPorts, companion_config

    ports = RunnerPorts.block(15000, 17000)
    old = "latency: {profile: xavier-mobile-v0}"
    as_profile = load_spec(
        _write(tmp_path, GOOD.replace(old, f"latency: {{profile: '{spelling}'}}"), "p.yaml")
    )
    as_fixed = load_spec(_write(tmp_path, GOOD.replace(old, "latency: {fixed_ms: 45}"), "f.yaml"))
    assert as_profile == as_fixed and as_profile.latency_spec == LatencyChoice(fixed_ms=45.0)
    assert _validate_ids(as_profile) is as_profile  # not looked up as a profile id
    assert companion_config(as_profile, ports, tmp_path) == companion_config(as_fixed, ports, tmp_path)
    assert spec_to_dict(as_profile)["latency"] == {"fixed_ms": 45.0}


@pytest.mark.parametrize("spelling", ["fixed:abc", "-5ms"])
def test_a_bad_fixed_latency_spelling_names_the_field(tmp_path, spelling):
    text = GOOD.replace("latency: {profile: xavier-mobile-v0}", f"latency: {{profile: '{spelling}'}}")
    with pytest.raises(ConfigError) as exc:
        load_spec(_write(tmp_path, text))
    msg = str(exc.value)
    assert "latency.profile" in msg and spelling in msg and "\n" not in msg
