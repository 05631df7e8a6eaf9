"""The onboard install (``pip install .[onboard]``): the companion imports, answers ``run --help`` and
builds its default-style pipeline (the ONNX tracker, ``pvtpp-m`` on NumPy) without the extras."""

import tomllib

from tests.blocked_imports import NOT_ONBOARD, ROOT, run_without


def _names(requirements):
    import re

    return {re.split(r"[<>=\[; ]", r, maxsplit=1)[0].lower() for r in requirements}


def test_the_onboard_extra_brings_none_of_the_heavy_packages_and_all_brings_them():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    onboard = _names(project["dependencies"]) | _names(extras["onboard"])
    heavy = {"torch", "jsbsim", "eclipse-zenoh", "mavsdk", "matplotlib", "tqdm"}
    assert not onboard & heavy
    assert {"numpy", "pyyaml", "pymavlink", "pyserial", "opencv-python-headless", "onnxruntime"} <= onboard
    everything = set().union(*(_names(extras[e]) for e in ("onnx", "train", "plots", "sim")))
    assert heavy <= everything
    assert extras["all"] == ["pvtpp-companion[onboard,onnx,train,plots,sim]"]
    assert "-e '.[all,dev]'" in (ROOT / "Makefile").read_text()


def test_companion_run_help_and_print_config_work_without_the_extras():
    code = "from companion.cli import main\nsys.exit(main())\n"
    out = run_without(NOT_ONBOARD, code, args=["run", "--help"])
    assert out.returncode == 0, out.stderr.decode()
    assert b"--vehicle" in out.stdout
    out = run_without(
        NOT_ONBOARD, code, args=["run", "--print-config", "--set", "tracking.tracker=siamrpn-tiny-onnx"]
    )
    assert out.returncode == 0, out.stderr.decode()
    assert b"siamrpn-tiny-onnx" in out.stdout


def test_every_companion_module_imports_and_the_onnx_pipeline_builds_without_the_extras():
    code = (
        "import importlib, pkgutil, companion\n"
        "for m in pkgutil.walk_packages(companion.__path__, 'companion.'):\n"
        "    importlib.import_module(m.name)\n"
        "from companion import factory\n"
        "t = factory.load_tracker('siamrpn-tiny-onnx')\n"
        "p = factory.load_predictor('pvtpp-m')\n"
        "print(type(t).__name__, type(p.network).__name__, sorted(m for m in sys.modules if m.split('.')[0] in _BLOCKED))\n"
    )
    out = run_without(NOT_ONBOARD, code)
    assert out.returncode == 0, out.stderr.decode()
    assert out.stdout.decode().split() == ["OnnxSiamRPNTracker", "NumpyMotionNet", "[]"]


def test_the_blocker_blocks():
    out = run_without(["torch"], "import torch\n")
    assert out.returncode != 0
    assert b"blocked by the test" in out.stderr
