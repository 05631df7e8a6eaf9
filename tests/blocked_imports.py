"""Run Python code in a child interpreter where some top-level modules cannot be imported, as on an
install without them (``pip install .[onboard]`` has no torch, jsbsim, zenoh, mavsdk, matplotlib,
tqdm): a ``sys.meta_path`` finder that refuses them comes before every other finder."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: what the onboard install lacks (the sim / train / plots / onnx extras, and the other packages)
NOT_ONBOARD = (
    "torch",
    "jsbsim",
    "zenoh",
    "mavsdk",
    "matplotlib",
    "tqdm",
    "onnx",
    "onnxscript",
    "flight_sim",
    "missions",
)

_PREAMBLE = """\
import sys
_BLOCKED = {blocked!r}
class _Refuse:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in _BLOCKED:
            raise ImportError(f"No module named {{name!r}} (blocked by the test)")
sys.meta_path.insert(0, _Refuse())
"""


def run_without(
    blocked: Iterable[str], code: str, timeout_s: float = 120.0, args: Iterable[str] = ()
) -> subprocess.CompletedProcess[bytes]:
    """``python -c PREAMBLE+code`` from the repository root with ``blocked`` unimportable."""
    src = _PREAMBLE.format(blocked=set(blocked)) + code
    env = {**os.environ, "MAVLINK20": "1", "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-c", src, *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        timeout=timeout_s,
        check=False,
    )


def stdout_without(blocked: Iterable[str], code: str, **kw) -> bytes:
    """:func:`run_without` for code that must succeed: its stdout; the child's stderr fails the test."""
    out = run_without(blocked, code, **kw)
    assert out.returncode == 0, out.stderr.decode()
    return out.stdout
