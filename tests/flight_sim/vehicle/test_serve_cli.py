import subprocess
import sys

from tests.processes import interrupt, reaped


def _cli(*args, timeout=60):
    return subprocess.run(
        [sys.executable, "-m", "flight_sim.cli", "serve", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_unknown_scenario_lists_known_ones():
    out = _cli("--scenario", "follow-nothing-v9", "--no-camera")
    assert out.returncode == 2
    assert (
        "follow-nothing-v9" in out.stdout
        and "follow-car-v0" in out.stdout
        and "follow-person-v0" in out.stdout
    )


def test_help_names_the_agreed_options():
    out = _cli("--help")
    for opt in (
        "--scenario",
        "--seed",
        "--realtime",
        "--lockstep",
        "--mavlink",
        "--autopilot",
        "--zenoh-listen",
    ):
        assert opt in out.stdout


def test_free_lockstep_run_reports_real_time_factor():
    out = _cli(
        "--lockstep", "--no-camera", "--duration", "2", "--mavlink", "udpout:127.0.0.1:14650",
        "--zenoh-listen", "tcp/127.0.0.1:17510",
    )  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    assert "2.00 s simulated" in out.stdout
    # 2 s at the default stream rates: 1 Hz heartbeats x2 components + streams (~100 msg/s)
    sent = int(out.stdout.split("MAVLink sent [")[1].split("]")[0])
    assert 180 < sent < 300


def test_lockstep_participant_needs_lockstep():
    out = _cli("--no-camera", "--lockstep-participant", "companion", "--mavlink", "udpout:127.0.0.1:14651")
    assert out.returncode == 2 and "needs --lockstep" in out.stdout


def test_scenario_override_file(tmp_path):
    import json

    import pytest

    from flight_sim.serve import ServeConfig, SimServer

    good = tmp_path / "override.json"
    good.write_text(
        json.dumps({"vehicle_start_ned_m": [0.0, 5.0, -30.0], "wind": {"mean_ne_m_s": [1.0, 2.0]}})
    )
    srv = SimServer(
        ServeConfig(
            scenario="follow-car-v0",
            scenario_override=str(good),
            camera=False,
            mavlink=("udpout:127.0.0.1:14652",),
        )
    )
    try:
        s = srv.vehicle.state
        assert abs(s.east_m - 5.0) < 0.01 and abs(s.down_m - -30.0) < 0.05
        assert srv.vehicle.config.wind.mean_ne_m_s == (1.0, 2.0)
    finally:
        srv.close()
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicle_start_nde_m: [0, 0, -10]\n")
    with pytest.raises(ValueError, match="vehicle_start_nde_m"):
        SimServer(ServeConfig(scenario="follow-car-v0", scenario_override=str(bad), camera=False))
    out = _cli("--scenario-override", str(bad), "--no-camera", "--mavlink", "udpout:127.0.0.1:14653")
    assert out.returncode == 2 and str(bad) in out.stdout
    bomb = tmp_path / "bomb.yaml"  # 9 levels of 9 aliases: refused, not expanded
    bomb.write_text(
        "\n".join(
            ['a: &a ["x","x","x","x","x","x","x","x","x"]']
            + [f"{c}: &{c} [{', '.join(['*' + q] * 9)}]" for q, c in zip("abcdefgh", "bcdefghi")]
        )
    )
    with pytest.raises(ValueError, match="not allowed"):
        SimServer(ServeConfig(scenario="follow-car-v0", scenario_override=str(bomb), camera=False))


def test_busy_zenoh_port_and_udpin_lockstep_link_are_refused():
    import zenoh

    from companion.wire import zenoh_config

    holder = zenoh.open(zenoh_config(listen=["tcp/127.0.0.1:17511"]))
    try:
        out = _cli(
            "--lockstep",
            "--no-camera",
            "--zenoh-listen",
            "tcp/127.0.0.1:17511",
            "--mavlink",
            "udpout:127.0.0.1:14654",
        )
        assert out.returncode == 2 and "zenoh could not open" in out.stdout, out.stdout + out.stderr
    finally:
        holder.close()
    out = _cli(
        "--lockstep",
        "--no-camera",
        "--lockstep-participant",
        "companion",
        "--mavlink",
        "udpin:127.0.0.1:14655",
    )
    assert out.returncode == 2 and "udpin" in out.stdout


def test_yaml_config_with_set_and_cli_precedence(tmp_path):
    cfg = tmp_path / "serve.yaml"
    cfg.write_text(
        "mode: lockstep\ncamera: false\nduration_s: 1.0\nmavlink: ['udpout:127.0.0.1:14656']\nzenoh_listen: ['tcp/127.0.0.1:17512']\n"
    )
    out = _cli("--config", str(cfg), "--set", "autopilot=ardupilot", "--duration", "0.5")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "lockstep, autopilot ardupilot" in out.stdout and "0.50 s simulated" in out.stdout
    bad = tmp_path / "bad.yaml"
    bad.write_text("mode: lockstep\nphysics_hertz: 300\n")
    out = _cli("--config", str(bad))
    assert out.returncode == 2 and "flight-sim: error:" in out.stderr and "physics_hertz" in out.stderr


def test_sigint_stops_a_server_started_with_sigint_ignored():
    """A background job of a non-interactive shell (or a mission started from one) inherits SIGINT
    ignored; the server must still stop on it (the supervisor's first stop step), not wait for the
    SIGTERM that follows."""
    import os
    import signal

    proc = subprocess.Popen(
        [sys.executable, "-m", "flight_sim.cli", "serve", "--lockstep", "--no-camera",
         "--lockstep-participant", "companion", "--mavlink", "udpout:127.0.0.1:14653",
         "--zenoh-listen", "tcp/127.0.0.1:17653"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"},
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )  # fmt: skip
    with reaped(proc):
        first = ""  # up to our banner (JSBSim's comes first): printed once the server is built
        for line in proc.stdout:
            first += line
            if line.startswith("flight-sim serve: lockstep"):
                break
        assert "flight-sim serve: lockstep" in first, first
        rest, _ = interrupt(proc, 30)  # a bound: ignored, it would wait 60 s for the participant
    assert proc.returncode == 0, first + rest
    assert "s simulated in" in rest
