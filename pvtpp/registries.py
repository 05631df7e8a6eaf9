"""The project's registries. Each sub-package registers its entries here by id -> "module:attr".

Entries are imported lazily; registering costs nothing at start-up.
"""

from __future__ import annotations

from pvtpp.registry import Registry

TRACKERS = Registry("tracker")
PREDICTORS = Registry("predictor")
DATASETS = Registry("dataset")
LATENCY_PROFILES = Registry("latency profile")

ALL = {
    "trackers": TRACKERS,
    "predictors": PREDICTORS,
    "datasets": DATASETS,
    "latency-profiles": LATENCY_PROFILES,
}
