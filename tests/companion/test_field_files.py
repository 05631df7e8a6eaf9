"""The field deployment files: the example config loads, the unit runs the doctor before the companion."""

from __future__ import annotations

import configparser

from companion.config import CompanionConfig
from pvtpp.config import load_config
from tests.blocked_imports import ROOT


def test_the_example_field_config_loads_and_names_the_torch_free_runtime():
    config = load_config(CompanionConfig, str(ROOT / "deploy" / "companion.yaml"), [])
    assert config.vehicle.url == "serial:/dev/ttyTHS1:921600"
    assert config.tracking.tracker == "siamrpn-tiny-onnx"
    assert config.gcs.url == "vehicle"


def test_the_systemd_unit_checks_first_restarts_on_failure_and_keeps_a_log_directory():
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.optionxform = str
    unit.read(ROOT / "deploy" / "pvtpp-companion.service")
    service = unit["Service"]
    assert service["ExecStartPre"].split()[1:3] == ["doctor", "--config"]
    assert service["ExecStart"].split()[1:2] == ["run"]
    assert service["Restart"] == "on-failure"
    assert service["LogsDirectory"] == "pvtpp"
    assert "/etc/pvtpp/companion.yaml" in service["ExecStart"]


def _dockerfile() -> list[tuple[str, str]]:
    """(instruction, arguments) of deploy/Dockerfile.l4t, continuation lines joined, comments dropped."""
    text = (ROOT / "deploy" / "Dockerfile.l4t").read_text()
    joined = text.replace("\\\n", " ")
    out = []
    for line in joined.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), " ".join(rest.split())))
    return out


def test_the_l4t_dockerfile_installs_the_onboard_part_and_starts_as_the_unit_does():
    steps = _dockerfile()
    args = dict(a.split("=", 1) for w, a in steps if w == "ARG" and "=" in a)
    assert args["L4T_IMAGE"].startswith("nvcr.io/nvidia/l4t-jetpack:r35.")  # JetPack 5 (Xavier's last)
    copied = [a.split()[:-1] for w, a in steps if w == "COPY"]
    for sources in copied:
        for src in sources:
            if "$" not in src:
                assert (ROOT / src).exists(), f"Dockerfile copies {src}, which the repository lacks"
    runs = " ".join(a for w, a in steps if w == "RUN")
    assert "pip install --no-cache-dir -c constraints.txt '.[onboard]'" in runs
    assert "onboard = [" in (ROOT / "pyproject.toml").read_text()
    assert any(w == "USER" and a != "root" for w, a in steps)
    assert ("STOPSIGNAL", "SIGINT") in steps
    (cmd,) = [a for w, a in steps if w == "CMD"]
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.optionxform = str
    unit.read(ROOT / "deploy" / "pvtpp-companion.service")
    service = unit["Service"]
    for line in (service["ExecStartPre"], service["ExecStart"]):
        command = " ".join(line.split()[1:])  # the same companion command line, without the venv path
        assert f"companion {command}" in cmd, f"the container does not run {command!r} as the unit does"
    assert cmd.index("doctor") < cmd.index("exec companion run")
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert {".git", ".venv", ".venv38"} <= set(ignored)
