from __future__ import annotations  # (the PEP 585 / 604 annotations below then load on Python 3.8 too)

from dataclasses import dataclass, field
from typing import Literal

import pytest

from pvtpp.config import ConfigError, load_config, to_dict


@dataclass(frozen=True)
class Control:
    standoff_m: float = 20.0
    altitude_m: float = 25.0


@dataclass(frozen=True)
class Spec:
    name: str
    seed: int = 0
    clock: Literal["lockstep", "realtime"] = "lockstep"
    control: Control = field(default_factory=Control)
    sigmas: list[float] = field(default_factory=list)
    checkpoint: str | None = None


def _write(tmp_path, text):
    p = tmp_path / "spec.yaml"
    p.write_text(text)
    return p


def test_loads_nested_and_overrides(tmp_path):
    p = _write(tmp_path, "name: a\nseed: 7\ncontrol: {standoff_m: 12}\nsigmas: [0, 0.5]\n")
    s = load_config(Spec, p, ["control.altitude_m=30", "clock=realtime"])
    assert s == Spec("a", 7, "realtime", Control(12.0, 30.0), [0.0, 0.5], None)
    assert to_dict(s)["control"] == {"standoff_m": 12.0, "altitude_m": 30.0}


def test_unknown_key_names_key_and_file(tmp_path):
    p = _write(tmp_path, "name: a\ncontrol: {standof_m: 12}\n")
    with pytest.raises(ConfigError) as err:
        load_config(Spec, p)
    msg = str(err.value)
    assert str(p) in msg and "control.standof_m" in msg and "unknown key" in msg and "standoff_m" in msg


def test_mistyped_values(tmp_path):
    for text, key in [
        ("name: a\nseed: seven\n", "seed"),
        ("name: a\nseed: 1.5\n", "seed"),
        ("name: a\nclock: fast\n", "clock"),
        ("name: a\ncontrol: 3\n", "control"),
        ("name: a\nsigmas: [0, x]\n", "sigmas[1]"),
        ("name: a\ncontrol: {altitude_m: .nan}\n", "control.altitude_m"),
        ("seed: 1\n", "name"),
    ]:
        with pytest.raises(ConfigError) as err:
            load_config(Spec, _write(tmp_path, text))
        assert f"key '{key}'" in str(err.value), (text, str(err.value))


def test_bad_override_and_bad_yaml(tmp_path):
    p = _write(tmp_path, "name: a\n")
    with pytest.raises(ConfigError, match="control.nope"):
        load_config(Spec, p, ["control.nope=1"])
    with pytest.raises(ConfigError, match="a.b=value"):
        load_config(Spec, p, ["justakey"])
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(Spec, _write(tmp_path, "name: [unclosed\n"))
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(Spec, tmp_path / "missing.yaml")


# the "billion laughs": 9 levels of 9 aliases, a few hundred bytes that expand to 9**9 strings
ALIAS_BOMB = "\n".join(
    ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    + [f"{c}: &{c} [{', '.join(['*' + p] * 9)}]" for p, c in zip("abcdefgh", "bcdefghi")]
    + ["name: *i"]
)


def test_alias_bomb_is_refused_at_once_with_the_line(tmp_path):
    assert len(ALIAS_BOMB) < 600
    with pytest.raises(ConfigError) as exc:
        load_config(Spec, _write(tmp_path, ALIAS_BOMB))
    msg = str(exc.value)
    assert "spec.yaml" in msg and "not allowed" in msg and "line 1" in msg
    assert len(msg) < 600


def test_a_plain_anchor_is_refused_too(tmp_path):
    with pytest.raises(ConfigError, match="anchors"):
        load_config(Spec, _write(tmp_path, "name: &n x\n"))


def test_error_messages_quote_bad_values_briefly(tmp_path):
    big = "[" + ", ".join(["1"] * 5000) + "]"
    path = _write(tmp_path, f"name: n\nseed: {big}\n")
    with pytest.raises(ConfigError) as exc:
        load_config(Spec, path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: ")  # the file named in full, however long its path
    assert "key 'seed'" in msg and "expected an integer" in msg and "<list of 5000 items>" in msg
    assert len(msg) - len(str(path)) < 150
    path = _write(tmp_path, f"name: n\nseed: '{'x' * 10000}'\n")
    with pytest.raises(ConfigError) as exc:
        load_config(Spec, path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: ") and len(msg) - len(str(path)) < 150 and "..." in msg


def test_override_values_are_parsed_without_aliases():
    with pytest.raises(ConfigError, match="aliases"):
        load_config(Spec, None, ["name=*x"])


@dataclass(frozen=True)
class Modes:
    mode: Literal["off", "kf"] = "kf"
    switch: Literal["on", "off", "auto"] = "auto"
    answer: Literal["yes", "no"] = "yes"
    clock: Literal["lockstep", "realtime"] = "lockstep"


def test_a_choice_yaml_reads_as_a_boolean_is_taken_back_as_its_word(tmp_path):
    """YAML 1.1 reads ``off`` / ``on`` / ``yes`` / ``no`` as booleans: ``input_filter: off`` (or
    ``--set tracking.input_filter=off``) arrives as False and is the choice ``off``."""
    p = _write(tmp_path, "mode: off\nswitch: on\nanswer: no\n")
    assert load_config(Modes, p) == Modes("off", "on", "no")
    assert load_config(Modes, None, ["mode=off", "switch=off", "answer=yes"]) == Modes("off", "off", "yes")
    # a boolean where no choice is spelt so is still refused, naming the choices
    with pytest.raises(ConfigError, match="key 'clock': must be one of 'lockstep', 'realtime', got False"):
        load_config(Modes, None, ["clock=off"])
