"""Sequence datasets: the contract (:mod:`pvtpp.data.base`) and loaders for the UAV benchmarks."""

from pvtpp.data.base import Dataset, DatasetError, FrameSource, Sequence

__all__ = ["Dataset", "DatasetError", "FrameSource", "Sequence"]
