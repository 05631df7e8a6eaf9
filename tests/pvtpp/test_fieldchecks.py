"""pvtpp.fieldchecks: the messages name the class (or label), the field (with its index) and the value."""

from __future__ import annotations  # (the PEP 585 / 604 annotations below then load on Python 3.8 too)

import math
from dataclasses import dataclass

import pytest

from pvtpp.fieldchecks import (
    at_least,
    finite,
    non_negative,
    positive,
    require_finite,
    require_in_range,
    require_integer,
    require_non_negative,
    require_positive,
)


@dataclass(frozen=True)
class Spec:
    a_m: float = 1.0
    b_s: float = 0.0
    start_ne_m: tuple[float, float] = (0.0, 0.0)
    points_ne_m: tuple[tuple[float, float], ...] = ((0.0, 0.0), (1.0, 2.0))
    n: int = 3


def test_valid_values_pass():
    s = Spec()
    require_finite(s, "a_m", "b_s", "start_ne_m", "points_ne_m", "n")
    require_positive(s, "a_m", "n")
    require_non_negative(s, "a_m", "b_s", "points_ne_m")


@pytest.mark.parametrize(
    ("check", "spec", "names", "message"),
    [
        (require_finite, Spec(a_m=math.nan), ("b_s", "a_m"), "Spec.a_m must be finite, got nan"),
        (
            require_finite,
            Spec(start_ne_m=(0.0, math.inf)),
            ("start_ne_m",),
            r"Spec.start_ne_m\[1\] must be finite, got inf",
        ),
        (
            require_finite,
            Spec(points_ne_m=((0.0, 0.0), (1.0, 2.0), (3.0, -math.inf))),
            ("points_ne_m",),
            r"Spec.points_ne_m\[2\]\[1\] must be finite, got -inf",
        ),
        (require_positive, Spec(b_s=0.0), ("a_m", "b_s"), "Spec.b_s must be > 0, got 0.0"),
        (require_positive, Spec(a_m=math.inf), ("a_m",), "Spec.a_m must be finite, got inf"),
        (require_positive, Spec(n=0), ("n",), "Spec.n must be > 0, got 0"),
        (require_non_negative, Spec(b_s=-0.5), ("b_s",), "Spec.b_s must be >= 0, got -0.5"),
        (require_non_negative, Spec(b_s=math.nan), ("b_s",), "Spec.b_s must be finite, got nan"),
    ],
)
def test_failures_name_class_field_and_value(check, spec, names, message):
    with pytest.raises(ValueError, match=f"^{message}$"):
        check(spec, *names)


def test_where_replaces_the_class_name():
    with pytest.raises(ValueError, match=r"^tracking\.a_m must be > 0, got -1\.0$"):
        require_positive(Spec(a_m=-1.0), "a_m", where="tracking")


@pytest.mark.parametrize(
    ("value", "hi_open", "message"),
    [
        (11.0, False, r"^Spec\.a_m must be in \[1, 10\], got 11\.0$"),
        (10.0, True, r"^Spec\.a_m must be in \[1, 10\), got 10\.0$"),
        (math.nan, False, r"^Spec\.a_m must be in \[1, 10\], got nan$"),
        (0.5, False, r"^Spec\.a_m must be in \[1, 10\], got 0\.5$"),
    ],
)
def test_range_check_shows_the_bounds(value, hi_open, message):
    require_in_range(Spec(a_m=1.0), "a_m", 1, 10, hi_open=hi_open)
    require_in_range(Spec(a_m=10.0), "a_m", 1, 10)
    with pytest.raises(ValueError, match=message):
        require_in_range(Spec(a_m=value), "a_m", 1, 10, hi_open=hi_open)


def test_integer_fields_are_whole_numbers_not_bools_and_at_least_the_minimum():
    require_integer(Spec(), "n")
    require_integer(Spec(n=1), "n", minimum=1)
    for bad, where, message in (
        (Spec(n=True), None, "Spec.n must be an integer, got True"),
        (Spec(n=2.0), None, "Spec.n must be an integer, got 2.0"),
        (Spec(n=0), "search", "search.n must be >= 1, got 0"),
    ):
        with pytest.raises(ValueError) as err:
            require_integer(bad, "n", minimum=1, where=where)
        assert str(err.value) == message


class _FormatError(Exception):
    pass


def test_values_that_are_not_fields_get_the_same_rules_and_messages():
    assert finite("t_s", 2) == 2.0 and type(finite("t_s", 2)) is float
    positive("fps", 30.0)
    non_negative("rms_deg", 0.0)
    at_least("gap_frames", 1, 1)
    for check, args, error, message in (
        (finite, ("World.step_to: t_s", math.nan), ValueError, "World.step_to: t_s must be finite, got nan"),
        (positive, ("fps", 0.0), ValueError, "fps must be > 0, got 0.0"),
        (positive, ("fps", math.inf), ValueError, "fps must be finite, got inf"),
        (
            non_negative,
            ("gimbal shake rms_deg", -1.0),
            ValueError,
            "gimbal shake rms_deg must be >= 0, got -1.0",
        ),
        (at_least, ("gap_frames", 0, 1), ValueError, "gap_frames must be >= 1, got 0"),
        (at_least, ("seed", math.nan, 0), ValueError, "seed must be >= 0, got nan"),
    ):
        with pytest.raises(error) as err:
            check(*args)
        assert str(err.value) == message
    with pytest.raises(_FormatError, match=r"^run\.jsonl:1: fps must be > 0, got -30$"):
        positive("run.jsonl:1: fps", -30, error=_FormatError)  # a file format's own error class
    with pytest.raises(_FormatError, match=r"^n must be >= 1, got 0$"):
        at_least("n", 0, 1, error=_FormatError)
