"""The onboard selection collects on an install without the extras (checked in the main suite on 3.11
too, so that a torch import added to a listed file shows before a 3.8 run)."""

from __future__ import annotations

from tests.blocked_imports import NOT_ONBOARD, run_without

_COLLECT = (
    "import pytest\n"
    "sys.exit(pytest.main(['--collect-only', '-q', '-p', 'no:cacheprovider', '-p', 'tests.onboard.selection']))\n"
)


def test_the_selection_collects_without_the_extras_and_leaves_out_what_needs_them():
    # flight_sim's camera model is test_target_state's reference: it imports without jsbsim (blocked)
    out = run_without(set(NOT_ONBOARD) - {"flight_sim"}, _COLLECT)
    text = out.stdout.decode()
    assert out.returncode == 0, text[-3000:] + out.stderr.decode()
    ids = [line for line in text.splitlines() if "::" in line]
    files = {i.split("::")[0] for i in ids}
    assert "tests/companion/test_doctor.py" in files and "tests/onboard/test_compat.py" in files
    assert not any(f.startswith(("tests/flight_sim/", "tests/missions/")) for f in files)
    assert not any("kf-learned" in i or "test_zenoh_" in i for i in ids)
