"""The tools' shared entry point: one-line errors, exit codes, global flags anywhere."""

import subprocess
import sys

import pytest

from pvtpp.cliutil import make_parser, run
from pvtpp.config import ConfigError
from tests.processes import interrupt, reaped


def _tool(raise_exc):
    parser, sub = make_parser("tool", "a test tool", "1.0")
    p = sub.add_parser("go")
    p.add_argument("--name", default="x")

    def go(args):
        if raise_exc is not None:
            raise raise_exc
        return 0

    p.set_defaults(func=go)
    return parser


@pytest.mark.parametrize(
    "exc, code, text",
    [
        (
            ConfigError("spec.yaml", "control.altitude_m", "must be positive"),
            2,
            "spec.yaml: key 'control.altitude_m'",
        ),
        (ValueError("bad checkpoint 'x.pt'"), 2, "bad checkpoint 'x.pt'"),
        (FileNotFoundError(2, "No such file or directory", "missing.yaml"), 2, "missing.yaml"),
        (RuntimeError("the server\nwent away"), 1, "internal error: RuntimeError: the server went away"),
    ],
)
def test_errors_are_one_line_with_the_right_exit_code(capsys, exc, code, text):
    assert run(_tool(exc), ["go"]) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tool: ") and text in err
    assert "Traceback" not in err
    if code == 1:
        assert "--debug" in err


def test_debug_anywhere_on_the_line_lets_the_traceback_through():
    with pytest.raises(ValueError, match="boom"):
        run(_tool(ValueError("boom")), ["go", "--name", "y", "--debug"])


def test_verbose_after_the_sub_command_sets_debug_logging(monkeypatch):
    levels = []
    monkeypatch.setattr("pvtpp.cliutil.setup_logging", lambda v: levels.append(v))
    assert run(_tool(None), ["go", "-v"]) == 0
    assert run(_tool(None), ["-v", "go"]) == 0
    assert run(_tool(None), ["go"]) == 0
    assert levels == [1, 1, 0]


def test_a_double_dash_ends_the_global_flags(capsys):
    parser, sub = make_parser("tool", "t", "1")
    p = sub.add_parser("echo")
    p.add_argument("rest", nargs="*")
    seen = []
    p.set_defaults(func=lambda a: seen.append(a.rest))
    assert run(parser, ["echo", "--", "--debug"]) == 0
    assert seen == [["--debug"]]


_EXIT = """
import atexit, sys
from pvtpp import cliutil
atexit.register(lambda: print("teardown ran", flush=True))
print("written", end="")  # no newline, no flush: exit_process must flush it
if sys.argv[1] == "skip":
    cliutil.skip_interpreter_teardown()
cliutil.exit_process(3)
"""


@pytest.mark.parametrize("mode", ["skip", "keep"])
def test_exit_process_skips_the_teardown_only_when_a_sub_command_asked_for_it(mode):
    out = subprocess.run(
        [sys.executable, "-c", _EXIT, mode], capture_output=True, text=True, timeout=60, check=False
    )
    assert out.returncode == 3
    assert out.stdout == ("written" if mode == "skip" else "writtenteardown ran\n")


_SLEEPER = """
import sys, time
from pvtpp.cliutil import make_parser, run
parser, sub = make_parser("sleeper", "a tool that waits", "0")
def wait(args):
    print("ready", flush=True)
    time.sleep(60)
sub.add_parser("wait").set_defaults(func=wait)
sys.exit(run(parser, ["wait"]))
"""


def test_a_tool_started_with_sigint_ignored_still_stops_on_sigint():
    import signal

    proc = subprocess.Popen(
        [sys.executable, "-c", _SLEEPER],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),  # a background job's start
    )
    with reaped(proc):
        assert proc.stdout.readline().strip() == "ready"
        _, err = interrupt(proc, 30)
    assert proc.returncode == 130, err
    assert "sleeper: interrupted" in err
