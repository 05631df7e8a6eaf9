"""Tracking records on disk and in memory, shared by the benchmark and the flight.

``raw`` (:class:`~pvtpp.records.raw.RawSequence`, arrays for scoring), ``jsonl`` (the JSON-lines
format: the one line reader and the one writer), ``flightlog`` (the record types and the one
reader of a raw-results file or flight log), ``official`` (the official toolkit's pickles), ``mission`` (a mission's ``ground_truth.jsonl`` and
flight log, read back).
"""
