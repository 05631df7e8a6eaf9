"""Headerless attitude against ``flight-sim serve`` in lockstep: the same short flight twice (the
``follow-car-v1`` road, whose light gimbal shakes 0.75 deg RMS, so a frame's attitude matters:
without ego-motion compensation its CLE is 11.3 px against 3.7 px), once
with the frame headers' attitude (the simulator's) and once with it stripped
(``camera.attitude=telemetry``: each frame's attitude and position rebuilt from ATTITUDE,
GIMBAL_DEVICE_ATTITUDE_STATUS and LOCAL_POSITION_NED, interpolated to its capture time). The
latency-aware CLE of the boxes the controller used stays within 10 % (issue 13's acceptance), and
the flight log says which attitude was used."""

from __future__ import annotations

from pathlib import Path

import pytest

from pvtpp.records.flightlog import read_flight_log
from tests.lockstep_pair import fly_pair

pytestmark = pytest.mark.slow  # two 5 s lockstep flights: ~95 s here


def fly(tmp: Path, name: str, zport: int, mport: int, attitude: str) -> Path:
    log = tmp / f"{name}.jsonl"
    fly_pair(
        ["serve", "--lockstep", "--scenario", "follow-car-v1",
         "--mavlink", f"udpout:127.0.0.1:{mport}", "--zenoh-listen", f"tcp/127.0.0.1:{zport}",
         "--lockstep-participant", "companion", "--duration", "5"],
        ["run", "--lockstep",
         "--vehicle", f"udpin:127.0.0.1:{mport}", "--camera", f"zenoh://127.0.0.1:{zport}",
         "--gcs", f"udpout:127.0.0.1:{mport + 1}", "--log", str(log),
         "--set", "tracking.tracker=gt-noise", "--set", "tracking.predictor=pvtpp-m",
         "--set", "tracking.latency=xavier-siamrpn-mobile", "--set", "tracking.init_from_ground_truth=true",
         "--set", f"camera.attitude={attitude}", "--set", "lockstep.timeout_s=30"],
        companion_timeout_s=240,
        sim_timeout_s=120,
    ).check()  # fmt: skip
    return log


def mean_cle(log: Path) -> float:
    cle = [r.cle_pred_px for r in read_flight_log(log).records if r.cle_pred_px is not None]
    assert len(cle) > 80
    return sum(cle) / len(cle)


def attitude_records(log: Path) -> list[dict]:
    return [r for r in read_flight_log(log).other_records if r.get("type") == "attitude_source"]


def test_stripped_header_attitude_rebuilt_from_telemetry_keeps_the_cle_within_10_percent(tmp_path):
    with_header = fly(tmp_path, "header", 17651, 14781, "auto")
    stripped = fly(tmp_path, "telemetry", 17652, 14783, "telemetry")
    assert attitude_records(with_header) == []  # every frame had its header's attitude
    recs = attitude_records(stripped)
    assert [r["source"] for r in recs] == ["telemetry"], recs
    a, b = mean_cle(with_header), mean_cle(stripped)
    assert abs(b - a) <= 0.10 * a, f"CLE with headers {a:.3f} px, attitude from telemetry {b:.3f} px"
