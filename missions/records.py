"""What a mission records and how it reads it back: the readers and the writer live in
:mod:`pvtpp.records.mission` (shared with ``companion cle``, which may not import ``missions``)."""

from pvtpp.records.mission import FrameTruth, TruthWriter, read_flight, read_truth

__all__ = ["FrameTruth", "TruthWriter", "read_flight", "read_truth"]
