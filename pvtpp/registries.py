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

# ----- predictors (pvtpp/predictors) ----------------------------------------------------------------
PREDICTORS.register("none", "pvtpp.predictors.none:NoPredictor", "no compensation: the latest tracker box")
PREDICTORS.register(
    "kf", "pvtpp.predictors.kalman:KalmanPredictor", "constant-velocity Kalman filter (sAP toolkit)"
)
PREDICTORS.register(
    "pvt-dual-kf",
    "pvtpp.predictors.kalman:DualKalmanPredictor",
    "PVT 2021 dual KF (pre- and post-forecaster)",
)
PREDICTORS.register(
    "kf-learned", "pvtpp.predictors.kalman:LearnedKalmanPredictor", "KF with learned noise matrices (KF†)"
)
PREDICTORS.register("pvtpp-m", "pvtpp.predictors.learned:MotionPredictor", "PVT++ motion predictor P_M")
PREDICTORS.register("pvtpp-v", "pvtpp.predictors.learned:VisualPredictor", "PVT++ visual predictor P_V")
PREDICTORS.register("pvtpp-mv", "pvtpp.predictors.learned:JointPredictor", "PVT++ joint predictor P_MV")
