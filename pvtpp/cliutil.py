"""Helpers shared by the project's command-line tools (logging set-up, sub-command plumbing)."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from pvtpp.config import ConfigError
from pvtpp.registry import UnknownEntryError


def setup_logging(verbose: int = 0) -> None:
    """INFO by default, DEBUG with -v; only CLIs call this."""
    level = logging.DEBUG if verbose > 0 else logging.INFO
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Shows every option's default in ``--help`` (``(default: X)``) unless its help already says
    it; options without a default (None, off switches, empty lists) get nothing added."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "%(default)" in text or "default" in text.lower() or not shows_default(action):
            return action.help
        return f"{text} (default: %(default)s)"


def shows_default(action: argparse.Action) -> bool:
    """Whether ``--help`` should name ``action``'s default: an option whose default is a value."""
    default = action.default
    if not action.option_strings or default is None or default is argparse.SUPPRESS:
        return False
    if (isinstance(default, bool) and action.nargs == 0) or isinstance(action, argparse._CountAction):
        return False  # switches (store_true / store_false) and counters (-v)
    return not (isinstance(default, (list, tuple)) and not default)


class ToolParser(argparse.ArgumentParser):
    """The parser of every tool and of all its sub-commands: ``--help`` shows the defaults
    (:class:`DefaultsHelpFormatter`, also where a sub-command asks for argparse's own)."""

    def __init__(self, *args: Any, formatter_class: type = DefaultsHelpFormatter, **kwargs: Any) -> None:
        if formatter_class in (argparse.HelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
            formatter_class = DefaultsHelpFormatter
        super().__init__(*args, formatter_class=formatter_class, **kwargs)


class DeprecatedAlias(argparse.Action):
    """An old spelling of an option: works as the new one (``dest``, ``type``, append or store, as
    ``append`` says) and warns on stderr once per use."""

    def __init__(self, option_strings: Sequence[str], dest: str, new: str, append: bool = False, **kw: Any):
        self.new, self.append = new, append
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(f"{parser.prog}: warning: {option_string} is deprecated, use {self.new}", file=sys.stderr)
        if self.append:
            items = list(getattr(namespace, self.dest, None) or [])
            setattr(namespace, self.dest, [*items, values])
        else:
            setattr(namespace, self.dest, values)


def parse_list(text: str) -> list[str]:
    """One comma-separated list option's value (``a,b``); empty items dropped, none at all an error."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError("expected a comma-separated list")
    return items


def add_list_option(
    p: argparse.ArgumentParser,
    flag: str,
    parse: Callable[[str], list[str]],
    help: str,
    *,
    deprecated: Sequence[str] = (),
    required: bool = False,
    default: Sequence[str] = (),
) -> None:
    """``flag`` repeated or comma-separated (``--predictor a,b --predictor c``: ``[[a, b], [c]]``,
    flatten with :func:`flat`), with old spellings that still work but warn. ``default`` is only
    shown in the help: pass it to :func:`flat` too. A ``required`` flag with old spellings is
    checked by :func:`flat` (argparse would not count the old spelling as the flag given)."""
    dest = flag.lstrip("-").replace("-", "_")
    shown = f"{help}, comma-separated or repeated" + (f" (default: {','.join(default)})" if default else "")
    p.add_argument(
        flag, dest=dest, type=parse, action="append", required=required and not deprecated, help=shown
    )
    for old in deprecated:
        p.add_argument(
            old, dest=dest, type=parse, action=DeprecatedAlias, new=flag, append=True, help=argparse.SUPPRESS
        )


def flat(
    groups: Sequence[Sequence[str]] | None, default: Sequence[str] = (), required: str = ""
) -> list[str]:
    """The items of a repeated list option (see :func:`add_list_option`), or ``default``; with
    ``required`` (the flag's name) none given is a ``ValueError`` (one line and exit 2)."""
    items = [x for g in groups for x in g] if groups else list(default)
    if required and not items:
        raise ValueError(f"{required} is required")
    return items


def make_parser(prog: str, description: str, version: str) -> tuple[argparse.ArgumentParser, object]:
    parser = ToolParser(prog=prog, description=description)
    parser.add_argument("--version", action="version", version=f"{prog} {version}")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="debug logging (anywhere on the line)"
    )
    parser.add_argument(
        "--debug", action="store_true", help="print the traceback of an error (anywhere on the line)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    return parser, sub


def add_subcommands(sub: object, modules: Sequence[str]) -> None:
    """Each module exposes ``add_parser(subparsers)`` and sets ``func`` on its parser."""
    for name in modules:
        importlib.import_module(name).add_parser(sub)


@dataclass(frozen=True)
class Tool:
    """A command-line tool: its name, description (``doc``'s first line), version and the modules
    that add its sub-commands (plus ``extra(subparsers)`` for its own small commands).

    A tool's ``cli`` module is ``TOOL = Tool(...)``, ``build_parser = TOOL.build_parser``,
    ``main = TOOL.main``; the console script points at ``main``.
    """

    prog: str
    doc: str
    version: str
    modules: tuple[str, ...]
    extra: Callable[[Any], None] | None = None

    def build_parser(self) -> argparse.ArgumentParser:
        return make_tool_parser(self.prog, self.doc, self.version, self.modules, self.extra)

    def main(self, argv: Sequence[str] | None = None) -> int:
        return run(self.build_parser(), argv)


#: set by a sub-command that has closed and flushed everything it opened (see :func:`exit_process`)
_SKIP_TEARDOWN = False


def skip_interpreter_teardown() -> None:
    """Say that this process has closed every file, session and thread it opened: :func:`exit_process`
    may then end it without the interpreter's teardown (after a flight, torch's alone takes 0.3-3 s).
    For a long-running sub-command (``companion run``, ``flight-sim serve``) once it is done."""
    global _SKIP_TEARDOWN
    _SKIP_TEARDOWN = True


def exit_process(code: int) -> None:
    """End a tool run as ``python -m``: ``sys.exit(code)``, or, after :func:`skip_interpreter_teardown`,
    flush the standard streams and the logging handlers and end the process at once."""
    if not _SKIP_TEARDOWN:
        sys.exit(code)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # closed or broken: nothing more to write there
            stream.flush()
    logging.shutdown()
    os._exit(code)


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


#: flags of every tool that may stand anywhere on the command line, not only before the sub-command
_GLOBAL_FLAGS = {
    "-v": ("verbose", 1),
    "-vv": ("verbose", 2),
    "--verbose": ("verbose", 1),
    "--debug": ("debug", 1),
}

#: errors that mean "the input was bad" (a file, a value, a config): one line and exit status 2
BAD_INPUT_ERRORS: tuple[type[BaseException], ...] = (ConfigError, UnknownEntryError, ValueError, OSError)


def _split_global_flags(argv: Sequence[str]) -> tuple[list[str], dict[str, int]]:
    """Take the global flags out of ``argv`` wherever they stand (up to a ``--``)."""
    rest: list[str] = []
    found = {"verbose": 0, "debug": 0}
    args = list(argv)
    for i, tok in enumerate(args):
        if tok == "--":
            rest.extend(args[i:])
            break
        if tok in _GLOBAL_FLAGS:
            name, n = _GLOBAL_FLAGS[tok]
            found[name] += n
        else:
            rest.append(tok)
    return rest, found


def interruptible() -> None:
    """Make SIGINT raise KeyboardInterrupt also in a process started with SIGINT ignored (every
    background job of a non-interactive shell: CI, nohup, scripts), where Python installs no handler
    of its own: a tool stops on SIGINT as the mission runner and its users send it. Its children
    then start with SIGINT at its default (an exec resets a handled signal)."""
    if (
        threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    ):
        signal.signal(signal.SIGINT, signal.default_int_handler)


def run(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse, set up logging, run the sub-command.

    Expected errors (bad input: a config, a file, a value, an unknown id) print one line
    ``prog: error: ...`` and return 2; anything else prints one line and returns 1. ``--debug``
    (anywhere on the line) lets the exception through with its traceback.
    """
    argv, flags = _split_global_flags(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    verbose = args.verbose + flags["verbose"]
    debug = bool(args.debug or flags["debug"])
    setup_logging(verbose)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    interruptible()
    try:
        return int(func(args) or 0)
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130
    except BAD_INPUT_ERRORS as exc:
        if debug:
            raise
        print(f"{parser.prog}: error: {_message(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        if debug:
            raise
        print(
            f"{parser.prog}: internal error: {type(exc).__name__}: {_message(exc)} "
            "(run again with --debug for the traceback)",
            file=sys.stderr,
        )
        return 1


def _message(exc: BaseException) -> str:
    """The exception's text on one line, at most 500 characters."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename is not None and str(exc.filename) not in text:
        text = f"{exc.filename}: {text}"
    return text if len(text) <= 500 else f"{text[:497]}..."


def add_config_arguments(
    p: argparse.ArgumentParser, config_help: str, what: str, example: str, applied: str = "--config and --set"
) -> None:
    """``--config FILE``, ``--set KEY=VALUE`` (repeatable; ``args.set``) and ``--print-config`` for a
    command driven by the dataclass config ``what`` (read back with :func:`resolved_config`, or by the
    command's own code where options of its own apply too: ``applied`` says which, in the help)."""
    p.add_argument("--config", metavar="FILE", help=config_help)
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"override a config key, e.g. --set {example} (repeatable)",
    )
    p.add_argument(
        "--print-config",
        action="store_true",
        help=f"print the resolved {what} ({applied} applied) as YAML and exit",
    )


def resolved_config(cls: type, args: argparse.Namespace) -> Any | None:
    """The config of a command set up by :func:`add_config_arguments`: defaults, then the file, then
    the overrides. With ``--print-config`` it is printed as YAML and None is returned (the command
    then exits 0). A bad key or value is a ``ConfigError`` (one line and exit 2 from :func:`run`)."""
    import yaml

    from pvtpp.config import load_config, to_dict

    cfg = load_config(cls, args.config, args.set)
    if args.print_config:
        print(yaml.safe_dump(to_dict(cfg), sort_keys=False), end="")
        return None
    return cfg
