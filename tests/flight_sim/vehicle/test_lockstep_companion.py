"""Slow: `flight-sim serve --lockstep` with the real `companion run --lockstep`, twice, same seed."""

import hashlib

import pytest

from tests.lockstep_pair import fly_pair


def _run(tmp_path, i: int):
    mav, gcs, cam, zport = 14644 + i, 14646 + i, 14648 + i, 17505 + i
    tlog = tmp_path / f"run{i}.tlog"
    run = fly_pair(
        [
            "serve", "--lockstep", "--lockstep-participant", "companion",
            "--duration", "4", "--seed", "5", "--mavlink", f"udpout:127.0.0.1:{mav}",
            "--mavlink", f"udpout:127.0.0.1:{gcs}", "--zenoh-listen", f"tcp/127.0.0.1:{zport}",
            "--lockstep-timeout", "30", "--tlog", str(tlog),
        ],
        [
            "run", "--lockstep", "--vehicle", f"udpin:127.0.0.1:{mav}",
            "--camera", f"zenoh://127.0.0.1:{zport}", "--gcs", f"udpout:127.0.0.1:{cam}",
            "--log", str(tmp_path / f"flight{i}.jsonl"), "--set", "tracking.latency=45ms",
            "--set", "lockstep.timeout_s=5",
        ],
        companion_timeout_s=120,
        sim_timeout_s=60,
    )  # fmt: skip
    run.check()
    comp, out = run.companion, run.sim_output
    assert "201 ticks" in comp.stdout, comp.stdout
    return hashlib.sha256(tlog.read_bytes()).hexdigest(), out


@pytest.mark.slow
def test_sim_and_companion_lockstep_are_bit_identical(tmp_path):
    a, out_a = _run(tmp_path, 0)
    b, _ = _run(tmp_path, 1)
    assert "121 frames" in out_a
    assert int(out_a.split("received [")[1].split(",")[0]) > 0  # the companion's messages reached the sim
    assert a == b
