"""The suite's schedule under pytest-xdist (tests/conftest.py): the socket tests stay together."""

from __future__ import annotations

import re
from pathlib import Path

from tests.conftest import SOCKET_TEST_DIRS, work_unit

ROOT = Path(__file__).resolve().parent.parent

#: what a test that binds a port or starts the simulator or the companion writes (the words
#: joined here so that this file does not match itself)
_SOCKET_WORDS = re.compile(
    "|".join(
        re.escape(w)
        for w in (
            "udp" + "in",
            "udp" + "out",
            "tcp" + "in",
            "zenoh" + ".open",
            "socket" + ".socket",
            "mavlink" + "_connection",
            "run" + "_mission",
            "make" + "_rig",
            "Sim" + "Server",
            "Runner" + "Ports",
        )
    )
)


def test_socket_folders_are_one_work_unit_and_the_rest_goes_by_module():
    assert work_unit("tests/companion/test_wire.py::test_x") == "sockets"
    assert work_unit("tests/flight_sim/vehicle/test_lockstep.py::test_y[px4]") == "sockets"
    assert work_unit("tests/docs/test_doc_commands.py::test_doc_block_runs[docs/a.md:3]") == "sockets"
    assert work_unit("tests/flight_sim/scene/test_world.py::test_z") == "tests/flight_sim/scene/test_world.py"
    assert work_unit("tests/pvtpp/test_config.py::test_a") == "tests/pvtpp/test_config.py"
    # a folder whose name only starts like a socket folder is not one
    assert work_unit("tests/companionx/test_b.py::test_c") == "tests/companionx/test_b.py"
    for d in SOCKET_TEST_DIRS:
        assert (ROOT / d).is_dir(), d


def test_no_test_outside_the_socket_folders_opens_a_socket():
    """A test module elsewhere runs beside the socket tests under ``make test``: one that binds a
    port there could take a port a socket test holds."""
    offenders = []
    for path in sorted((ROOT / "tests").rglob("test_*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if work_unit(rel) == "sockets" or path == Path(__file__).resolve():
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if _SOCKET_WORDS.search(line):
                offenders.append(f"{rel}:{n}: {line.strip()}")
    assert not offenders, "move these tests into one of SOCKET_TEST_DIRS:\n" + "\n".join(offenders)
