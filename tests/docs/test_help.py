"""Every sub-command of the four tools shows its defaults in ``--help`` and spells the shared
flags the same way (``--out`` for outputs, ``--predictor`` repeated or comma-separated)."""

from __future__ import annotations

import argparse
import importlib

import pytest

from pvtpp.cliutil import shows_default

TOOLS = ("pvtpp.cli", "companion.cli", "flight_sim.cli", "missions.cli")


def _walk(parser: argparse.ArgumentParser, path: tuple[str, ...]):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _walk(sub, (*path, name))


def _commands():
    out = []
    for module in TOOLS:
        tool = importlib.import_module(module)
        parser = tool.build_parser()
        out += [(" ".join(path), p) for path, p in _walk(parser, (parser.prog,))]
    return out


COMMANDS = _commands()


def _value_texts(default) -> set[str]:
    texts = {str(default)}
    if isinstance(default, float):
        texts.add(f"{default:g}")
    return texts


def test_every_tool_has_its_sub_commands():
    names = {name for name, _ in COMMANDS}
    for expected in (
        "pvtpp bench run",
        "pvtpp tracker eval",
        "companion cle",
        "flight-sim serve",
        "mission sweep",
    ):
        assert expected in names


@pytest.mark.parametrize("name, parser", COMMANDS, ids=[n for n, _ in COMMANDS])
def test_every_option_with_a_default_shows_it_in_help(name, parser):
    formatter = parser._get_formatter()
    missing = []
    for action in parser._actions:
        if not shows_default(action) or action.help == argparse.SUPPRESS:
            continue
        text = formatter._expand_help(action) if action.help else ""
        if not any(v in text for v in _value_texts(action.default)):
            missing.append(f"{'/'.join(action.option_strings)} (default {action.default!r}): {text!r}")
    assert not missing, f"{name}: options whose --help does not show the default: {missing}"


OUTPUT_FLAGS = ("--json", "--plot", "--csv", "--output", "--report")


@pytest.mark.parametrize("name, parser", COMMANDS, ids=[n for n, _ in COMMANDS])
def test_outputs_are_named_out(name, parser):
    visible = [
        s
        for a in parser._actions
        if a.help != argparse.SUPPRESS
        for s in a.option_strings
        if s in OUTPUT_FLAGS
    ]
    assert not visible, f"{name}: outputs are --out (and files beside it), not {visible}"


@pytest.mark.parametrize("name, parser", COMMANDS, ids=[n for n, _ in COMMANDS])
def test_predictor_lists_are_spelled_predictor(name, parser):
    visible = {s for a in parser._actions if a.help != argparse.SUPPRESS for s in a.option_strings}
    assert "--predictors" not in visible, f"{name}: --predictor (repeated or comma-separated)"
