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
