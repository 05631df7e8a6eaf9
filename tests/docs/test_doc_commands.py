"""The docs' command blocks run as written (issue 17): every ``bash`` block of README.md and
docs/*.md, in order, each doc in its own scratch folder (the repository's files linked in, so
``missions/library/...`` and ``benchmarks/...`` resolve and ``out/`` is the scratch folder's own).

Sizes are shrunk by :mod:`tests.docs.shim` (``DOCTEST_SHRINK=0`` runs the docs' full sizes);
blocks marked ``slow`` run in ``make test-slow``; ``skip`` blocks say why in the doc. See
:mod:`tests.docs.blocks` for the markers.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.docs.blocks import ROOT, Block, MarkerError, blocks_of, doc_files
from tests.docs.shim import TOOLS

SHIM = Path(__file__).with_name("shim.py")
#: what a doc's scratch folder links from the repository
LINKED = ("README.md", "Makefile", "pyproject.toml", "constraints.txt", "benchmarks", "docs", "tests",
          "missions", "pvtpp", "companion", "flight_sim")  # fmt: skip


def _all_blocks() -> list[Block]:
    return [b for path in doc_files() for b in blocks_of(path)]


BASH = [b for b in _all_blocks() if b.language == "bash"]


def _param(b: Block):
    marks = [pytest.mark.slow] if b.mode == "slow" else []
    if b.mode == "skip":
        marks.append(pytest.mark.skip(reason=f"{b.id}: {b.reason}"))
    return pytest.param(b, id=b.id, marks=marks)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    """One scratch folder per doc (blocks of a doc run in order and may use each other's output)."""
    folders: dict[str, Path] = {}
    bin_dir = tmp_path_factory.mktemp("bin")
    for tool in (*TOOLS, "python"):
        script = bin_dir / tool
        script.write_text(f'#!/bin/sh\nexec "{sys.executable}" "{SHIM}" {tool} "$@"\n')
        script.chmod(0o755)

    def get(doc: str) -> Path:
        if doc not in folders:
            d = tmp_path_factory.mktemp(doc.replace("/", "_").replace(".md", ""))
            for name in LINKED:
                (d / name).symlink_to(ROOT / name)
            folders[doc] = d
        return folders[doc]

    get.bin = bin_dir  # type: ignore[attr-defined]
    return get


@pytest.mark.parametrize("block", [_param(b) for b in BASH])
def test_doc_block_runs(block: Block, scratch):
    env = {
        **os.environ,
        "PATH": f"{scratch.bin}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": str(ROOT),
        "MAVLINK20": "1",
        "MPLBACKEND": "Agg",
        "DOCTEST_PRINT_CONFIG": "1" if block.mode == "print-config" else "0",
    }
    proc = subprocess.run(
        ["bash", "-e", "-o", "pipefail", "-c", block.text],
        cwd=scratch(block.doc),
        env=env,
        capture_output=True,
        text=True,
        timeout=900 if block.mode == "slow" else 240,
    )
    tail = (proc.stdout[-3000:] + "\n--- stderr ---\n" + proc.stderr[-3000:]).strip()
    assert proc.returncode == 0, f"{block.id} failed (exit {proc.returncode}):\n{block.text}\n{tail}"


def test_every_doc_names_its_block_languages_and_markers():
    """A fence without a language, an unknown marker or a reasonless skip is an error, so no
    command block escapes the doc test silently."""
    blocks = _all_blocks()  # raises MarkerError on any of those
    assert len([b for b in blocks if b.language == "bash"]) >= 10
    assert all(b.reason for b in blocks if b.mode == "skip")


def _write(tmp_path, text: str) -> Path:
    p = tmp_path / "d.md"
    p.write_text(text)
    return p


def test_markers_are_read_and_bad_ones_refused(tmp_path):
    doc = "intro\n\n<!-- doc-test: skip (needs a serial port) -->\n```bash\ncompanion run --vehicle serial:/dev/ttyUSB0\n```\n"
    doc += "\n```bash\necho hi\n```\n<!-- doc-test: slow -->\n\n```bash\nmission demo --out x\n```\n```text\nsynopsis [--x]\n```\n"
    got = blocks_of(_write(tmp_path, doc), tmp_path)
    assert [(b.mode, b.reason, b.language) for b in got] == [
        ("skip", "needs a serial port", "bash"), ("run", "", "bash"), ("slow", "", "bash"), ("run", "", "text"),
    ]  # fmt: skip
    for bad, match in (
        ("```\nls\n```\n", "must name its language"),
        ("<!-- doc-test: skip -->\n```bash\nls\n```\n", "unknown doc-test marker"),
        ("<!-- doc-test: fast -->\n```bash\nls\n```\n", "unknown doc-test marker"),
        ("<!-- doc-test: slow -->\n```text\nls\n```\n", "only bash blocks run"),
    ):
        with pytest.raises(MarkerError, match=match):
            blocks_of(_write(tmp_path, bad), tmp_path)


def test_the_shim_shrinks_and_checks_print_config():
    from tests.docs.shim import extra_args

    assert extra_args("pvtpp", ["bench", "demo", "--out", "x"], {}) == ["--sequences", "2", "--frames", "60"]
    assert extra_args("pvtpp", ["bench", "demo"], {"DOCTEST_SHRINK": "0"}) == []
    assert extra_args("mission", ["validate", "a.yaml"], {}) == []
    assert extra_args("flight-sim", ["serve", "--lockstep"], {"DOCTEST_PRINT_CONFIG": "1"}) == [
        "--print-config"
    ]
    with pytest.raises(SystemExit, match="has no --print-config"):
        extra_args("flight-sim", ["list"], {"DOCTEST_PRINT_CONFIG": "1"})
