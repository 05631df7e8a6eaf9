"""The companion's flight log: the pvtpp record model under the names the companion used (aliases).

The log is a raw-results file of the benchmark with the flight's own fields; the record types,
the reader and the writer are :mod:`pvtpp.records.flightlog` (see its docstring for the lines),
the CLE summary and ``companion cle``'s scoring :mod:`pvtpp.bench.cle`. Every record is one
``write`` of a complete line, flushed at once: after ``kill -9`` the file holds every record
written, at most a partial last line, which the reader reports and drops.
"""

from __future__ import annotations

from pvtpp.records.flightlog import (
    FLIGHT_FORMAT,
    FlightLog,
    FlightLogWriter,
    FlightRecord,
    box_or_none,
    cle_px,
    num_or_none,
    read_flight_log,
)
from pvtpp.records.jsonl import SCHEMA
from pvtpp.records.raw import RawFormatError

__all__ = [
    "FLIGHT_FORMAT",
    "SCHEMA",
    "FlightLog",
    "FlightLogError",
    "FlightLogWriter",
    "FlightRecord",
    "box_or_none",
    "cle_px",
    "num_or_none",
    "read_flight_log",
]

#: the former name of the one record-format error (alias, to be rewired)
FlightLogError = RawFormatError
