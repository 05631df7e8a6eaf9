"""The project's registries. Each sub-package registers its entries here by id -> "module:attr".

Entries are imported lazily; registering costs nothing at start-up. Each registry's entries are one
table of ``(id, target, description)`` rows. The learned predictor kinds are one
:class:`~pvtpp.predictors.kinds.LearnedKind` each (:func:`register_learned_kind`), which also
registers their predictor id.
"""

from __future__ import annotations

from pvtpp.predictors.kinds import LearnedKind
from pvtpp.registry import Registry

TRACKERS = Registry("tracker")
PREDICTORS = Registry("predictor")
DATASETS = Registry("dataset")
LATENCY_PROFILES = Registry("latency profile")
#: kind ("motion", "visual", "joint") -> what loading, training and the registry need to know
LEARNED_KINDS: dict[str, LearnedKind] = {}

ALL = {
    "trackers": TRACKERS,
    "predictors": PREDICTORS,
    "datasets": DATASETS,
    "latency-profiles": LATENCY_PROFILES,
}


def _register_all(registry: Registry, rows: list[tuple[str, ...]]) -> None:
    """Rows of ``(id, target, description)``, or ``(id, target, description, weights)`` for an
    entry with shipped weights (``"module:attr"`` of their path)."""
    for row in rows:
        registry.register(*row)


def register_learned_kind(spec: LearnedKind) -> LearnedKind:
    """Register a learned predictor kind and its predictor id."""
    if spec.kind in LEARNED_KINDS and LEARNED_KINDS[spec.kind] != spec:
        raise ValueError(f"learned predictor kind {spec.kind!r} is already registered")
    PREDICTORS.register(spec.predictor_id, spec.predictor, spec.description)
    LEARNED_KINDS[spec.kind] = spec
    return spec


def learned_kind(kind: str) -> LearnedKind:
    """The registered kind; a ValueError names the known ones."""
    try:
        return LEARNED_KINDS[kind]
    except KeyError:
        raise ValueError(
            f"unknown predictor network kind {kind!r} (known: {', '.join(LEARNED_KINDS)})"
        ) from None


# ----- trackers (pvtpp.trackers; build with pvtpp.load_tracker(id, checkpoint=...)) ---------------
_register_all(
    TRACKERS,
    [
        (
            "siamrpn-mobilev2-v1",
            "pvtpp.trackers.siamrpn:SiamRPNTracker.mobilev2",
            "SiamRPN++ MobileNetV2 (pysot siamrpn_mobilev2_l234_dwxcorr; pass checkpoint=model.pth)",
        ),
        (
            "siamrpn-r50-v1",
            "pvtpp.trackers.siamrpn:SiamRPNTracker.r50",
            "SiamRPN++ ResNet-50 (pysot siamrpn_r50_l234_dwxcorr; pass checkpoint=model.pth)",
        ),
        (
            "siammask-r50-v1",
            "pvtpp.trackers.siammask:SiamMaskTracker.r50",
            "SiamMask ResNet-50 (pysot siammask_r50_l3, mask refine branch; needs checkpoint=model.pth)",
        ),
        (
            "siamrpn-tiny-v1",
            "pvtpp.trackers.siamrpn:SiamRPNTracker.tiny",
            "project-trained slim SiamRPN++ (shipped weights; the default tracker)",
            "pvtpp.trackers.siamrpn:DEFAULT_TINY_WEIGHTS",
        ),
        (
            "siamrpn-tiny-lt-v1",
            "pvtpp.trackers.siamrpn_lt:SiamRPNLongTermTracker",
            "siamrpn-tiny-v1 with long-term re-detection (wide search when unsure) and distractor awareness",
            "pvtpp.trackers.siamrpn:DEFAULT_TINY_WEIGHTS",  # v1's network
        ),
        (
            "siamrpn-tiny-adaptive-v1",
            "pvtpp.trackers.siamrpn_adaptive:SiamRPNAdaptiveTracker",
            "siamrpn-tiny-v1 with its exemplar updated on confident frames (keeps a turning car)",
            "pvtpp.trackers.siamrpn:DEFAULT_TINY_WEIGHTS",  # v1's network
        ),
        (
            "siamrpn-tiny-adaptive-v2",
            "pvtpp.trackers.siamrpn_adaptive:SiamRPNAdaptiveV2Tracker",
            "siamrpn-tiny-adaptive-v1 on siamrpn-tiny-v2's weights (tracks persons; the person missions' tracker)",
            "pvtpp.trackers.siamrpn_tiny_v2:TINY_V2_WEIGHTS",
        ),
        (
            "siamrpn-tiny-v2",
            "pvtpp.trackers.siamrpn_tiny_v2:tiny_v2",
            "siamrpn-tiny-v1 fine-tuned on the simulator's rendered flights (turning cars, look-alikes, persons)",
            "pvtpp.trackers.siamrpn_tiny_v2:TINY_V2_WEIGHTS",
        ),
        (
            "default",
            "pvtpp.trackers.siamrpn_adaptive:SiamRPNAdaptiveTracker",
            "the default tracker (siamrpn-tiny-adaptive-v1)",
            "pvtpp.trackers.siamrpn:DEFAULT_TINY_WEIGHTS",
        ),
        (
            "siamrpn-tiny-onnx-v1",
            "pvtpp.trackers.onnx_runtime:OnnxSiamRPNTracker",
            "siamrpn-tiny-v1 exported to ONNX, run by ONNX Runtime (no torch; checkpoint=an export folder)",
            "pvtpp.trackers.onnx_runtime:DEFAULT_TINY_EXPORT",  # a folder: template, search, manifest
        ),
        (
            "siamrpn-tiny-onnx-adaptive-v1",
            "pvtpp.trackers.onnx_runtime:OnnxAdaptiveTracker",
            "the default tracker (siamrpn-tiny-adaptive-v1) on ONNX Runtime (no torch; checkpoint=an export folder)",
            "pvtpp.trackers.onnx_runtime:DEFAULT_TINY_EXPORT",
        ),
        ("opencv-mil-v1", "pvtpp.trackers.opencv:mil", "OpenCV TrackerMIL (base wheel)"),
        ("opencv-kcf-v1", "pvtpp.trackers.opencv:kcf", "OpenCV TrackerKCF (needs opencv-contrib)"),
        ("opencv-csrt-v1", "pvtpp.trackers.opencv:csrt", "OpenCV TrackerCSRT (needs opencv-contrib)"),
        (
            "opencv-mosse-v1",
            "pvtpp.trackers.opencv:mosse",
            "OpenCV legacy TrackerMOSSE (needs opencv-contrib)",
        ),
        # the gt-noise oracle (bench)
        (
            "gt-noise-v1",
            "pvtpp.trackers.gt_noise:GtNoiseTracker",
            "oracle: ground truth + seeded noise, drift, scale error, dropouts (takes the GT in its constructor)",
        ),
    ],
)

# ----- datasets (bench) -------------------------------------------------------------------------
_register_all(
    DATASETS,
    [
        ("uav123-v1", "pvtpp.data.uav:load_uav123", "UAV123 annotations (loader: root -> Dataset)"),
        ("uav20l-v1", "pvtpp.data.uav:load_uav20l", "UAV20L annotations (loader: root -> Dataset)"),
        ("dtb70-v1", "pvtpp.data.dtb:load_dtb70", "DTB70 annotations (loader: root -> Dataset)"),
        (
            "sim-renders-v1",
            "pvtpp.data.renders:load_renders",
            "flight-sim dataset export (DTB70 layout, look-alike boxes; loader: root -> Dataset)",
        ),
        ("uavdt-v1", "pvtpp.data.uavdt:load_uavdt", "UAVDT SOT annotations (loader: root -> Dataset)"),
        (
            "folder-v1",
            "pvtpp.data.folder:load_folder",
            "plain folder of <video>.txt (loader: root -> Dataset)",
        ),
        (
            "synthetic-v1",
            "pvtpp.data.synthetic:make_synthetic",
            "seeded synthetic trajectories (make(**config) -> Dataset)",
        ),
    ],
)

# ----- latency profiles (bench) -----------------------------------------------------------------
_register_all(
    LATENCY_PROFILES,
    [
        (
            "xavier-siamrpn-mobile-v1",
            "pvtpp.bench.latency:XAVIER_SIAMRPN_MOBILE",
            "Jetson AGX Xavier, SiamRPN++ Mobile ~45 ms",
        ),
        ("xavier-siammask-v1", "pvtpp.bench.latency:XAVIER_SIAMMASK", "Jetson AGX Xavier, SiamMask ~71 ms"),
        (
            "xavier-siamrpn-r50-v1",
            "pvtpp.bench.latency:XAVIER_SIAMRPN_R50",
            "Jetson AGX Xavier, SiamRPN++ ResNet50 ~166 ms",
        ),
        ("ideal-v1", "pvtpp.bench.latency:IDEAL", "zero latency (offline upper bound)"),
        ("fixed-10ms-v1", "pvtpp.bench.latency:FAST_10MS", "10 ms per frame (faster than 30 fps)"),
    ],
)

# ----- predictors (pvtpp/predictors) ----------------------------------------------------------------
_register_all(
    PREDICTORS,
    [
        ("none", "pvtpp.predictors.none:NoPredictor", "no compensation: the latest tracker box"),
        ("kf", "pvtpp.predictors.kalman:KalmanPredictor", "constant-velocity Kalman filter (sAP toolkit)"),
        (
            "pvt-dual-kf",
            "pvtpp.predictors.kalman:DualKalmanPredictor",
            "PVT 2021 dual KF (pre- and post-forecaster)",
        ),
        (
            "kf-learned",
            "pvtpp.predictors.kalman:LearnedKalmanPredictor",
            "KF with learned noise matrices (KF†)",
        ),
        (
            "kf-joint",
            "pvtpp.predictors.kalman:JointKalmanPredictor",
            "KF with noise matrices learned jointly with the tracker (KF‡)",
        ),
        (
            "pvtpp-m-onnx",
            "pvtpp.predictors.onnx_runtime:OnnxMotionPredictor",
            "pvtpp-m's ONNX export run by ONNX Runtime (no torch)",
        ),
        (
            "pvtpp-v-onnx",
            "pvtpp.predictors.onnx_runtime:OnnxVisualPredictor",
            "pvtpp-v's ONNX export run by ONNX Runtime (no torch; the ONNX tracker's features)",
        ),
        (
            "pvtpp-mv-onnx",
            "pvtpp.predictors.onnx_runtime:OnnxJointPredictor",
            "pvtpp-mv's ONNX export run by ONNX Runtime (no torch; the ONNX tracker's features)",
        ),
        (
            "pvtpp-m-v2",
            "pvtpp.predictors.learned:MotionPredictorV2",
            "P_M fine-tuned on closed-loop flights too (stabilised view, flight latencies, tracker errors)",
        ),
    ],
)

# ----- learned predictors: one registration per kind ------------------------------------------------
_MOTION_ARGS = ("hidden_1", "hidden_2", "hidden_3", "num_input", "num_output")
_VISUAL_ARGS = ("dwconv_k", "dwconv_id", "dwconv_hd", "hidden_2", "hidden_3", "num_input", "num_output")
register_learned_kind(
    LearnedKind(
        kind="motion",
        predictor_id="pvtpp-m",
        predictor="pvtpp.predictors.learned:MotionPredictor",
        network="pvtpp.models.predictors:MotionPredictorNet",
        actor="pvtpp.train.actors:MotionActor",
        signature_key="temporal.0.weight",
        net_args=_MOTION_ARGS,
        description="PVT++ motion predictor P_M",
    )
)
register_learned_kind(
    LearnedKind(
        kind="visual",
        predictor_id="pvtpp-v",
        predictor="pvtpp.predictors.learned:VisualPredictor",
        network="pvtpp.models.predictors:VisualPredictorNet",
        actor="pvtpp.train.actors:VisualActor",
        signature_key="interact.0.weight",
        net_args=_VISUAL_ARGS,
        uses_visual_features=True,
        description="PVT++ visual predictor P_V",
    )
)
register_learned_kind(
    LearnedKind(
        kind="joint",
        predictor_id="pvtpp-mv",
        predictor="pvtpp.predictors.learned:JointPredictor",
        network="pvtpp.models.predictors:JointPredictorNet",
        actor="pvtpp.train.actors:JointActor",
        signature_key="interact_m.0.weight",
        net_args=(*_VISUAL_ARGS, "hidden_1"),
        uses_visual_features=True,
        pad="zeros",
        description="PVT++ joint predictor P_MV",
    )
)
