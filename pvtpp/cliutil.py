"""Helpers shared by the project's command-line tools (logging set-up, sub-command plumbing)."""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Callable, Sequence
from typing import Any

from pvtpp.config import ConfigError
from pvtpp.registry import UnknownEntryError


def setup_logging(verbose: int = 0) -> None:
    """INFO by default, DEBUG with -v; only CLIs call this."""
    level = logging.DEBUG if verbose > 0 else logging.INFO
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def make_parser(prog: str, description: str, version: str) -> tuple[argparse.ArgumentParser, object]:
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--version", action="version", version=f"{prog} {version}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    return parser, sub


def add_subcommands(sub: object, modules: Sequence[str]) -> None:
    """Each module exposes ``add_parser(subparsers)`` and sets ``func`` on its parser."""
    for name in modules:
        importlib.import_module(name).add_parser(sub)


def make_tool_parser(
    prog: str,
    doc: str,
    version: str,
    modules: Sequence[str],
    extra: Callable[[Any], None] | None = None,
) -> argparse.ArgumentParser:
    """The parser of a tool: its description is ``doc``'s first line, its sub-commands come from
    ``modules`` (and ``extra(subparsers)``, for a tool's own small commands)."""
    parser, sub = make_parser(prog, doc.splitlines()[0], version)
    if extra is not None:
        extra(sub)
    add_subcommands(sub, modules)
    return parser


def run(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    args = parser.parse_args(argv)
    setup_logging(args.verbose)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args) or 0)
    except (ConfigError, UnknownEntryError) as exc:
        # bad configuration or an unknown registry id: a clear message, not a traceback
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
