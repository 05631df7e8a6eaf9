import subprocess
import sys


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
