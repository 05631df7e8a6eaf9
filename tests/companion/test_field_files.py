"""The field deployment files: the example config loads, the unit runs the doctor before the companion."""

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
