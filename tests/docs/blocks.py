"""The fenced blocks of the docs and the doc-test markers before them.

Every fenced block names its language: ``bash`` blocks are commands and run (tests/docs); any other
(``text`` for synopses, layouts and diagrams, ``yaml``, ``python``...) is not. A ``bash`` block
may be preceded by one marker line::

    <!-- doc-test: skip (why: e.g. needs a serial port) -->   not run; the reason is required
    <!-- doc-test: slow -->                                    run by `make test-slow` only
    <!-- doc-test: print-config -->                            each command runs with --print-config
                                                               (servers and flights: the options are
                                                               checked, nothing is started)
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DOCS", "Block", "MarkerError", "blocks_of", "doc_files"]

ROOT = Path(__file__).resolve().parents[2]
DOCS = ("README.md", "docs")

_FENCE = re.compile(r"^(\s*)```(.*)$")
_MARKER = re.compile(r"^<!--\s*doc-test:\s*(.*?)\s*-->\s*$")
_SKIP = re.compile(r"^skip\s*\((.+)\)$")
#: the languages a fence may name (a typo would otherwise hide a command block)
LANGUAGES = {"bash", "text", "yaml", "json", "python", "ini", "csv"}


class MarkerError(ValueError):
    """A fence without a language, an unknown marker, or a skip without its reason."""


@dataclass(frozen=True)
class Block:
    doc: str  # path relative to the repository root
    line: int  # 1-based line of the opening fence
    language: str
    text: str
    mode: str = "run"  # run, slow, skip, print-config
    reason: str = ""  # why a block is skipped

    @property
    def id(self) -> str:
        return f"{self.doc}:{self.line}"


def doc_files(root: Path = ROOT) -> list[Path]:
    out = []
    for name in DOCS:
        p = root / name
        out += sorted(p.glob("*.md")) if p.is_dir() else [p]
    return out


def _mode(marker: str | None, where: str) -> tuple[str, str]:
    if marker is None:
        return "run", ""
    if marker in ("slow", "print-config"):
        return marker, ""
    skip = _SKIP.match(marker)
    if skip:
        return "skip", skip.group(1).strip()
    raise MarkerError(f"{where}: unknown doc-test marker {marker!r} (skip (reason), slow, print-config)")


def blocks_of(path: Path, root: Path = ROOT) -> list[Block]:
    """The fenced blocks of one markdown file, in order, with their markers."""
    doc = str(path.relative_to(root))
    lines = path.read_text().splitlines()
    out: list[Block] = []
    i = 0
    marker: str | None = None
    while i < len(lines):
        line = lines[i]
        m = _MARKER.match(line.strip())
        if m:
            marker = m.group(1)
            i += 1
            continue
        fence = _FENCE.match(line)
        if not fence:
            if line.strip():
                marker = None  # a marker belongs to the block right after it
            i += 1
            continue
        where = f"{doc}:{i + 1}"
        language = fence.group(2).strip()
        if language not in LANGUAGES:
            raise MarkerError(
                f"{where}: a fenced block must name its language ({sorted(LANGUAGES)}), got {language!r}"
            )
        body = []
        i += 1
        while i < len(lines) and not lines[i].strip().startswith("```"):
            body.append(lines[i])
            i += 1
        mode, reason = _mode(marker, where)
        if language != "bash" and marker is not None:
            raise MarkerError(
                f"{where}: a doc-test marker before a {language!r} block (only bash blocks run)"
            )
        out.append(Block(doc, int(where.rsplit(":", 1)[1]), language, "\n".join(body) + "\n", mode, reason))
        marker = None
        i += 1
    return out
