"""Visual trackers: the contract is in :mod:`pvtpp.trackers.base`."""

from pvtpp.trackers.base import Tracker, TrackerFeatures

__all__ = ["Tracker", "TrackerFeatures"]
