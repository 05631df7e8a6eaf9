"""``companion run`` and its configuration (YAML into dataclasses, unknown keys rejected)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.cli import main
from companion.config import CompanionConfig
from pvtpp.config import ConfigError, load_config

ROOT = Path(__file__).resolve().parents[2]


def test_defaults_work_against_flight_sim_serve(capsys):
    assert main(["run", "--print-config"]) == 0
    out = capsys.readouterr().out
    assert "url: udpin:0.0.0.0:14540" in out
    assert "url: 'zenoh:'" in out
    assert "url: udpout:127.0.0.1:14550" in out
    cfg = CompanionConfig()
    assert cfg.tracking.predictor == "pvtpp-m" and cfg.control.rate_hz >= 10


def test_yaml_config_unknown_and_bad_keys_rejected(tmp_path, capsys):
    good = tmp_path / "c.yaml"
    good.write_text("control:\n  rate_hz: 25\n  gimbal:\n    mode: angle\nsafety:\n  coast_s: 1.5\n")
    cfg = load_config(CompanionConfig, good)
    assert cfg.control.rate_hz == 25 and cfg.control.gimbal.mode == "angle" and cfg.safety.coast_s == 1.5
    bad = tmp_path / "bad.yaml"
    bad.write_text("control:\n  gimbal:\n    kp: 2\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: key 'control.gimbal.kp': unknown key"):
        load_config(CompanionConfig, bad)
    slow = tmp_path / "slow.yaml"
    slow.write_text("control:\n  rate_hz: 5\n")
    with pytest.raises(ConfigError, match="rate_hz must be >= 10"):
        load_config(CompanionConfig, slow)
    assert main(["run", "--config", str(bad)]) == 2
    assert "control.gimbal.kp" in capsys.readouterr().out
    assert main(["run", "--set", "gimbal.mode=sideways"]) == 2


def test_start_up_errors_are_one_clear_line(tmp_path, capsys):
    log = str(tmp_path / "f.jsonl")
    assert main(["run", "--set", "tracking.tracker=no-such-tracker", "--log", log]) == 1
    out = capsys.readouterr().out
    assert "unknown tracker 'no-such-tracker'" in out and "Known:" in out
    assert main(["run", "--set", "tracking.latency=no-such-profile", "--log", log]) == 1
    assert "no-such-profile" in capsys.readouterr().out
    assert not (tmp_path / "f.jsonl").exists()  # nothing was opened before the ids resolved


def test_companion_run_end_to_end_on_a_video(tmp_path):
    import cv2

    clip = tmp_path / "clip.avi"
    wr = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (160, 120))
    for i in range(45):
        img = np.full((120, 160, 3), 15, np.uint8)
        x = 40 + i
        img[50:70, x : x + 20] = 235
        wr.write(img)
    wr.release()
    log = tmp_path / "flight.jsonl"
    code = (
        "import sys\n"
        "from pvtpp.registries import TRACKERS, PREDICTORS\n"
        "TRACKERS.register('test-blob-v1', 'tests.companion.doubles:BlobTracker')\n"
        "PREDICTORS.register('test-cv-v1', 'tests.companion.doubles:ConstantVelocityPredictor')\n"
        "from companion.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    args = [
        "run",
        "--camera", f"file:{clip}",
        "--vehicle", "udpin:127.0.0.1:14771",
        "--gcs", "udpout:127.0.0.1:14772",
        "--log", str(log),
        "--duration", "3",
        "--set", "tracking.tracker=test-blob",
        "--set", "tracking.predictor=test-cv",
        "--set", "tracking.latency=30ms",
        "--set", "tracking.init_box_xywh=[38,48,24,24]",
    ]  # fmt: skip
    env = {**os.environ, "MAVLINK20": "1"}
    out = subprocess.run(
        [sys.executable, "-c", code, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "records" in out.stdout
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    assert lines[0]["type"] == "header" and lines[0]["tracker"] == "test-blob"
    results = [x for x in lines[1:] if x["type"] == "result"]
    assert len(results) > 20
    # the blob moved 1 px per frame: the tracker followed it
    last = results[-1]
    assert abs(last["box_xywh"][0] - (40 + last["frame_index"])) <= 2
