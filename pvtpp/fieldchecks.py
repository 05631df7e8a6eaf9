"""Field checks for frozen config dataclasses: one way to say "these fields must be finite / > 0 / >= 0 /
in a range".

Call them from ``__post_init__`` with the field names::

    def __post_init__(self) -> None:
        require_finite(self, "lateral_m", "jitter_deg")
        require_positive(self, "altitude_m", "jitter_period_s")
        require_non_negative(self, "lag_s", "smooth_s")

A failing check raises ``ValueError`` naming the class, the field, the rule broken and the value:
``ChaseSpec.lag_s must be finite, got nan``, ``ChaseSpec.lag_s must be >= 0, got -1.0``. A field that
holds a tuple (``start_ne_m``, ``points_ne_m``) is checked element by element and the message gives the
index (``TargetPath.points_ne_m[2][1] must be finite, got nan``). ``where`` replaces the class name in
the message where a better label exists (a config section such as ``tracking``).
``require_in_range(self, "hfov_deg", 1, 170)`` checks one field against closed (or, with ``hi_open``,
half-open) bounds; ``require_integer(self, "max_peaks", minimum=1)`` that a count is a whole number
(an ``int``, never a ``bool``), at least ``minimum``.

The same rules for a value that is not a dataclass field (a function's argument, a number read from
a file) take its label and the value: ``finite("t_s", t_s)``, ``positive("fps", fps)``,
``non_negative("rms_deg", rms_deg)``, ``at_least("gap_frames", gap_frames, 1)`` (a count, NaN never
is); ``error`` picks the exception class (a file format's own error), the message is the same:
``fps must be > 0, got 0.0``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

__all__ = [
    "at_least",
    "finite",
    "non_negative",
    "positive",
    "require_finite",
    "require_in_range",
    "require_integer",
    "require_non_negative",
    "require_positive",
]


def _values(label: str, value: object) -> Iterator[tuple[str, float]]:
    if isinstance(value, (tuple, list)):
        for i, v in enumerate(value):
            yield from _values(f"{label}[{i}]", v)
    else:
        yield label, value  # type: ignore[misc]


def _check(label: str, v: float, bound: str | None, error: type[Exception]) -> None:
    if not math.isfinite(v):
        raise error(f"{label} must be finite, got {v!r}")
    if (bound == "> 0" and not v > 0) or (bound == ">= 0" and not v >= 0):
        raise error(f"{label} must be {bound}, got {v!r}")


def _require(obj: object, names: tuple[str, ...], where: str | None, bound: str | None) -> None:
    owner = where or type(obj).__name__
    for name in names:
        for label, v in _values(name, getattr(obj, name)):
            _check(f"{owner}.{label}", v, bound, ValueError)


def finite(label: str, value: float, *, error: type[Exception] = ValueError) -> float:
    """``value`` as a float, if it is a finite number (``{label} must be finite, got nan``)."""
    v = float(value)
    _check(label, v, None, error)
    return v


def positive(label: str, value: float, *, error: type[Exception] = ValueError) -> None:
    """``value`` is finite and > 0."""
    _check(label, value, "> 0", error)


def non_negative(label: str, value: float, *, error: type[Exception] = ValueError) -> None:
    """``value`` is finite and >= 0."""
    _check(label, value, ">= 0", error)


def at_least(label: str, value: float, minimum: int, *, error: type[Exception] = ValueError) -> None:
    """A count or an index is at least ``minimum`` (``{label} must be >= 1, got 0``; NaN never is)."""
    if not value >= minimum:
        raise error(f"{label} must be >= {minimum}, got {value!r}")


def require_in_range(
    obj: object, name: str, lo: float, hi: float, *, hi_open: bool = False, where: str | None = None
) -> None:
    """The named field lies in ``[lo, hi]`` (``[lo, hi)`` with ``hi_open``); NaN never does.

    The message shows the bounds as given: ``CameraSpec.hfov_deg must be in [1, 170], got 200.0``.
    """
    v = getattr(obj, name)
    if not (lo <= v < hi if hi_open else lo <= v <= hi):
        owner = where or type(obj).__name__
        raise ValueError(f"{owner}.{name} must be in [{lo}, {hi}{')' if hi_open else ']'}, got {v!r}")


def require_finite(obj: object, *names: str, where: str | None = None) -> None:
    """Every named field (every element of a tuple field) is a finite number."""
    _require(obj, names, where, None)


def require_positive(obj: object, *names: str, where: str | None = None) -> None:
    """Every named field is finite and > 0."""
    _require(obj, names, where, "> 0")


def require_non_negative(obj: object, *names: str, where: str | None = None) -> None:
    """Every named field is finite and >= 0."""
    _require(obj, names, where, ">= 0")


def require_integer(obj: object, *names: str, minimum: int | None = None, where: str | None = None) -> None:
    """Every named field is an ``int`` (a ``bool`` is not), and at least ``minimum`` where given."""
    owner = where or type(obj).__name__
    for name in names:
        v = getattr(obj, name)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"{owner}.{name} must be an integer, got {v!r}")
        if minimum is not None:
            at_least(f"{owner}.{name}", v, minimum)
