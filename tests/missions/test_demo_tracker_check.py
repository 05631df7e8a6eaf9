"""`mission demo`'s check that the library's tracker is usable: cheap (no torch import in the
parent) for a tracker with shipped weights, and still a reason when it is not usable."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from missions import demo

ROOT = Path(__file__).resolve().parents[2]


def test_shipped_tracker_checked_without_importing_torch() -> None:
    code = (
        "import sys; from missions.demo import _tracker_usable; "
        "why = _tracker_usable('siamrpn-tiny-v1'); "
        "print(repr(why), 'torch' in sys.modules)"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["None", "False"]


def _point_weights_at(monkeypatch: pytest.MonkeyPatch, path: Path) -> None:
    import pvtpp.trackers

    monkeypatch.setattr(pvtpp.trackers, "shipped_weights", lambda name: path)


def test_missing_weights_are_a_reason(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _point_weights_at(monkeypatch, tmp_path / "gone.pt")
    why = demo._tracker_usable("siamrpn-tiny-v1")
    assert why is not None and why.startswith("FileNotFoundError") and "gone.pt" in why


def test_unreadable_weights_are_a_reason(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"version https://git-lfs.github.com/spec/v1\n")  # an LFS pointer, not weights
    _point_weights_at(monkeypatch, bad)
    assert demo._tracker_usable("siamrpn-tiny-v1").startswith("BadZipFile")
    other = tmp_path / "other.pt"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("readme.txt", "not a checkpoint")
    _point_weights_at(monkeypatch, other)
    assert "no data.pkl" in demo._tracker_usable("siamrpn-tiny-v1")


def test_no_torch_is_a_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "torch" else real(n, *a))
    assert demo._tracker_usable("siamrpn-tiny-v1") == "ModuleNotFoundError: torch is not installed"


def test_unknown_and_weightless_trackers() -> None:
    assert demo._tracker_usable("no-such-tracker-v9") is not None
    assert demo._tracker_usable("opencv-mil-v1") is None


@pytest.mark.parametrize(
    ("argv", "want"),
    [([], 3), (["--no-zero-latency"], 2), (["--jobs", "1"], 1), (["--predictor", "none,kf,pvtpp-m"], 4)],
)
def test_the_demo_flies_all_its_flights_at_once_unless_told(tmp_path, monkeypatch, argv, want) -> None:
    """Three lockstep flights at once on 2 cores: 41.0 s against 43.7 s two at a time (the third
    flew alone); ``--jobs`` still sets it."""
    import argparse

    import missions.compare

    seen = {}

    def fake_compare(spec, predictors, out, run_fn=None, jobs=1, zero_latency=True):
        seen["jobs"] = jobs
        Path(out).mkdir(parents=True, exist_ok=True)
        for name in ("comparison.md", "recovery.md"):
            (Path(out) / name).write_text("")
        (Path(out) / "recovery.csv").write_text("run,predictor,latency,cle_mean_px,recovery\n")
        return []

    monkeypatch.setattr(missions.compare, "compare", fake_compare)
    monkeypatch.setattr(demo, "_tracker_usable", lambda name: None)
    parser = argparse.ArgumentParser()
    demo.add_parser(parser.add_subparsers())
    args = parser.parse_args(["demo", "--out", str(tmp_path / "demo"), *argv])
    assert args.func(args) == 0
    assert seen["jobs"] == want
