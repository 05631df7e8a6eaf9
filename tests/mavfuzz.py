"""Seeded MAVLink fuzz material for the standing fuzz tests: random bytes, and well-framed messages
of every id of pymavlink's default MAVLink 2 dialect (``all``: common and the autopilots' own) with random field values (NaN, inf, extremes, random bits).

Everything is drawn from one ``numpy.random.Generator``, so a failing case repeats with its seed.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

m = mavutil.mavlink

_INT_RANGES = {
    "int8_t": (-(2**7), 2**7 - 1),
    "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
}
_FLOATS = (math.nan, math.inf, -math.inf, 1e30, -1e30, 3.4e38, 0.0, -1.0, 1e-30)


def _int(rng: np.random.Generator, lo: int, hi: int) -> int:
    pick = rng.integers(0, 4)
    if pick == 0:
        return lo
    if pick == 1:
        return hi
    # a random value over the whole range (Python ints: numpy cannot draw uint64 endpoints inclusive)
    return lo + int(rng.integers(0, 2**62)) * (hi - lo) // (2**62 - 1)


def _value(rng: np.random.Generator, ftype: str, length: int):
    def one():
        if ftype in _INT_RANGES:
            return _int(rng, *_INT_RANGES[ftype])
        if ftype in ("float", "double"):
            if rng.random() < 0.5:
                return _FLOATS[int(rng.integers(0, len(_FLOATS)))]
            return float(rng.normal(0.0, 1e4))
        raise ValueError(f"unknown MAVLink field type {ftype!r}")

    if ftype == "char":  # a char[N] field takes up to N bytes, a lone char exactly one
        n = int(rng.integers(0, length + 1)) if length else 1
        return bytes(int(b) for b in rng.integers(0, 256, n))
    if length:
        return [one() for _ in range(length)]
    return one()


def random_message(rng: np.random.Generator, cls) -> object:
    """One message of class ``cls`` with random field values."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    values = [_value(rng, t, lengths.get(name, 0)) for name, t in zip(cls.fieldnames, cls.fieldtypes)]
    return cls(*values)


def dialect_classes() -> list:
    """Every message class of the dialect, in id order."""
    return [m.mavlink_map[i] for i in sorted(m.mavlink_map)]


def random_frames(seed: int, per_id: int = 1) -> Iterator[tuple[int, bytes]]:
    """``(msg id, framed bytes)`` for ``per_id`` random messages of every dialect id, each from a
    random system / component, with a valid CRC (what a hostile but well-behaved sender emits)."""
    rng = np.random.default_rng(seed)
    packer = m.MAVLink(None)
    for cls in dialect_classes():
        for _ in range(per_id):
            packer.srcSystem = int(rng.integers(0, 256))
            packer.srcComponent = int(rng.integers(0, 256))
            msg = random_message(rng, cls)
            yield cls.id, msg.pack(packer)


def random_bytes(seed: int, n: int) -> bytes:
    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()
