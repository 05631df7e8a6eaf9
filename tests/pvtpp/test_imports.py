import subprocess
import sys


def test_import_pvtpp_is_light():
    code = (
        "import sys, pvtpp, pvtpp.cli, pvtpp.registries, companion.wire;"
        "import companion.cli, flight_sim.cli, missions.cli;"
        "[m.build_parser() for m in (pvtpp.cli, companion.cli, flight_sim.cli, missions.cli)];"
        "heavy = [m for m in ('torch', 'cv2', 'jsbsim', 'zenoh', 'pymavlink') if m in sys.modules];"
        "assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_clis_have_help():
    for mod in ("pvtpp.cli", "companion.cli", "flight_sim.cli", "missions.cli"):
        out = subprocess.run(
            [sys.executable, "-m", mod, "--help"], capture_output=True, text=True, check=True
        )
        assert "usage:" in out.stdout


def test_cli_config_errors_are_messages_not_tracebacks():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pvtpp.cli",
            "tracker",
            "train",
            "--set",
            "stepz=3",
            "--out",
            "/nonexistent/x.pt",
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert "stepz" in out.stderr and "unknown key" in out.stderr
    assert "Traceback" not in out.stderr
