"""pvtpp.compat: the Python 3.8 shims behave as the 3.11 standard library they stand in for (this file
runs on both: in the main suite and in the onboard selection on 3.8)."""

from __future__ import annotations

import collections.abc
import concurrent.futures
import dataclasses
import enum
import threading
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal, Optional, get_args, get_origin

import pytest

from pvtpp.compat import SLOTS, UNION_TYPES, StrEnum, get_type_hints, shutdown_cancelling
from pvtpp.config import ConfigError, from_dict
from pvtpp.types import Box, PredictionSource


class Colour(StrEnum):
    RED = "red"
    DARK_BLUE = enum.auto()


def test_str_enum_members_are_their_values_as_strings():
    assert isinstance(Colour.RED, str) and Colour.RED == "red"
    assert str(Colour.RED) == "red" and f"{Colour.RED}" == "red" and f"{Colour.RED:>5}" == "  red"
    assert Colour("red") is Colour.RED and Colour.DARK_BLUE == "dark_blue"
    assert str(PredictionSource.TRACKER) == "tracker"
    assert "-".join([Colour.RED, PredictionSource.INIT]) == "red-init"


def test_the_types_are_frozen_and_slotted_where_the_interpreter_can():
    box = Box(1, 2, 3, 4)
    with pytest.raises(dataclasses.FrozenInstanceError):
        box.x_px = 5.0  # type: ignore[misc]
    assert hasattr(Box, "__slots__") == bool(SLOTS)
    assert dataclasses.replace(box, w_px=6.0) == Box(1, 2, 6, 4)


@dataclasses.dataclass(frozen=True)
class Inner:
    gain: float = 1.0


@dataclasses.dataclass(frozen=True)
class Annotated604:
    name: str | None = None
    sizes: tuple[float, ...] = ()
    pair: tuple[int, str] = (0, "")
    table: dict[str, list[int]] = dataclasses.field(default_factory=dict)
    mode: Literal["a", "b"] = "a"
    inner: Inner | None = None
    path: Path | None = None
    old_style: Optional[int] = None  # noqa: UP045  (the typing form is understood as well)


def test_pep_604_and_585_annotation_strings_evaluate_on_this_interpreter():
    hints = get_type_hints(Annotated604)
    assert set(hints) == {f.name for f in dataclasses.fields(Annotated604)}
    for name in ("name", "inner", "path", "old_style"):
        assert hints[name] == Optional[hints[name].__args__[0]]
    assert get_origin(hints["sizes"]) is tuple and get_args(hints["sizes"]) == (float, Ellipsis)
    assert get_origin(hints["table"]) is dict and get_args(get_args(hints["table"])[1]) == (int,)
    cfg = from_dict(
        Annotated604,
        {
            "name": "x",
            "sizes": [1, 2.5],
            "pair": [3, "y"],
            "table": {"k": [1, 2]},
            "mode": "b",
            "inner": {"gain": 2},
            "path": "/tmp/p",
            "old_style": 4,
        },
    )
    assert cfg == Annotated604("x", (1.0, 2.5), (3, "y"), {"k": [1, 2]}, "b", Inner(2.0), Path("/tmp/p"), 4)
    assert from_dict(Annotated604, {"name": None, "inner": None}) == Annotated604()


class Hinted:
    table: Mapping[str, Any]
    hook: Callable[[int], str | None]


def test_abc_generics_in_annotations_evaluate_too():
    hints = get_type_hints(Hinted)
    assert get_origin(hints["table"]) is collections.abc.Mapping and get_args(hints["table"]) == (str, Any)
    assert get_origin(hints["hook"]) is collections.abc.Callable
    assert get_args(hints["hook"]) == ([int], Optional[str])


@pytest.mark.parametrize(
    ("data", "problem"),
    [
        ({"name": 3}, "expected a string"),
        ({"sizes": "1,2"}, "expected a list"),
        ({"pair": [1]}, "expected 2 items, got 1"),
        ({"table": {"k": ["x"]}}, "expected an integer"),
        ({"mode": "c"}, "must be one of 'a', 'b'"),
        ({"inner": {"gian": 1}}, "unknown key (known: gain)"),
    ],
)
def test_a_mistyped_key_is_still_refused_naming_it(data, problem):
    with pytest.raises(ConfigError) as err:
        from_dict(Annotated604, data, source="t.yaml")
    assert problem in str(err.value) and str(err.value).startswith("t.yaml: key '")


def test_union_types_is_what_get_origin_answers_for_both_spellings():
    from typing import Union

    hints = get_type_hints(Annotated604)
    assert get_origin(hints["name"]) in UNION_TYPES
    assert get_origin(Union[int, str]) in UNION_TYPES


def test_shutdown_cancelling_cancels_the_work_not_started_and_lets_the_running_one_finish():
    started, release = threading.Event(), threading.Event()

    def block() -> str:
        started.set()
        release.wait(10.0)
        return "done"

    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
    running = pool.submit(block)
    assert started.wait(10.0)
    queued = [pool.submit(str, i) for i in range(3)]
    shutdown_cancelling(pool, wait=False)
    assert all(f.cancelled() for f in queued) and not running.done()
    release.set()
    assert running.result(timeout=10.0) == "done"
    pool.shutdown(wait=True)
