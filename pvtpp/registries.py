"""The project's registries. Each sub-package registers its entries here by id -> "module:attr".

Entries are imported lazily; registering costs nothing at start-up.
"""

from __future__ import annotations

from pvtpp.registry import Registry

TRACKERS = Registry("tracker")
PREDICTORS = Registry("predictor")
DATASETS = Registry("dataset")
LATENCY_PROFILES = Registry("latency profile")

# ----- trackers (pvtpp.trackers; build with pvtpp.load_tracker(id, checkpoint=...)) ---------------
TRACKERS.register(
    "siamrpn-mobilev2-v1",
    "pvtpp.trackers.siamrpn:SiamRPNTracker.mobilev2",
    "SiamRPN++ MobileNetV2 (pysot siamrpn_mobilev2_l234_dwxcorr; pass checkpoint=model.pth)",
)
TRACKERS.register(
    "siamrpn-r50-v1",
    "pvtpp.trackers.siamrpn:SiamRPNTracker.r50",
    "SiamRPN++ ResNet-50 (pysot siamrpn_r50_l234_dwxcorr; pass checkpoint=model.pth)",
)
TRACKERS.register(
    "siamrpn-tiny-v1",
    "pvtpp.trackers.siamrpn:SiamRPNTracker.tiny",
    "project-trained slim SiamRPN++ (shipped weights; the default tracker)",
)
TRACKERS.register(
    "default", "pvtpp.trackers.siamrpn:SiamRPNTracker.tiny", "the default tracker (siamrpn-tiny-v1)"
)
TRACKERS.register("opencv-mil-v1", "pvtpp.trackers.opencv:mil", "OpenCV TrackerMIL (base wheel)")
TRACKERS.register("opencv-kcf-v1", "pvtpp.trackers.opencv:kcf", "OpenCV TrackerKCF (needs opencv-contrib)")
TRACKERS.register("opencv-csrt-v1", "pvtpp.trackers.opencv:csrt", "OpenCV TrackerCSRT (needs opencv-contrib)")
TRACKERS.register(
    "opencv-mosse-v1", "pvtpp.trackers.opencv:mosse", "OpenCV legacy TrackerMOSSE (needs opencv-contrib)"
)

ALL = {
    "trackers": TRACKERS,
    "predictors": PREDICTORS,
    "datasets": DATASETS,
    "latency-profiles": LATENCY_PROFILES,
}

# ----- trackers: gt-noise oracle (bench) --------------------------------------------------------
TRACKERS.register(
    "gt-noise-v1",
    "pvtpp.trackers.gt_noise:GtNoiseTracker",
    "oracle: ground truth + seeded noise, drift, scale error, dropouts (takes the GT in its constructor)",
)

# ----- datasets (bench) -------------------------------------------------------------------------
DATASETS.register("uav123-v1", "pvtpp.data.uav:load_uav123", "UAV123 annotations (loader: root -> Dataset)")
DATASETS.register("uav20l-v1", "pvtpp.data.uav:load_uav20l", "UAV20L annotations (loader: root -> Dataset)")
DATASETS.register("dtb70-v1", "pvtpp.data.dtb:load_dtb70", "DTB70 annotations (loader: root -> Dataset)")
DATASETS.register(
    "uavdt-v1", "pvtpp.data.uavdt:load_uavdt", "UAVDT SOT annotations (loader: root -> Dataset)"
)
DATASETS.register(
    "folder-v1", "pvtpp.data.folder:load_folder", "plain folder of <video>.txt (loader: root -> Dataset)"
)
DATASETS.register(
    "synthetic-v1",
    "pvtpp.data.synthetic:make_synthetic",
    "seeded synthetic trajectories (make(**config) -> Dataset)",
)

# ----- latency profiles (bench) -----------------------------------------------------------------
LATENCY_PROFILES.register(
    "xavier-siamrpn-mobile-v1",
    "pvtpp.bench.latency:XAVIER_SIAMRPN_MOBILE",
    "Jetson AGX Xavier, SiamRPN++ Mobile ~45 ms",
)
LATENCY_PROFILES.register(
    "xavier-siammask-v1", "pvtpp.bench.latency:XAVIER_SIAMMASK", "Jetson AGX Xavier, SiamMask ~71 ms"
)
LATENCY_PROFILES.register(
    "xavier-siamrpn-r50-v1",
    "pvtpp.bench.latency:XAVIER_SIAMRPN_R50",
    "Jetson AGX Xavier, SiamRPN++ ResNet50 ~166 ms",
)
LATENCY_PROFILES.register("ideal-v1", "pvtpp.bench.latency:IDEAL", "zero latency (offline upper bound)")
LATENCY_PROFILES.register(
    "fixed-10ms-v1", "pvtpp.bench.latency:FAST_10MS", "10 ms per frame (faster than 30 fps)"
)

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
