"""The companion's configuration: one dataclass per component, loaded from YAML by :mod:`pvtpp.config`.

:class:`CompanionConfig` is the whole file (``companion run --config``); unknown keys are rejected
with the file and the dotted key. Cross-field rules that a config must meet before anything is
opened are checked here (:func:`lockstep_problem`), so ``--print-config`` and a mission's config
check see them too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

from companion.appearance import AppearanceWatchConfig
from companion.box_gate import BoxGateConfig
from companion.control import FollowConfig, GimbalConfig
from companion.forecast_guard import ForecastGuardConfig
from companion.horizon import HorizonConfig
from companion.mavlink_endpoint import parse_serial
from companion.mavlink_ids import COMPONENT_CAMERA, COMPONENT_ONBOARD_COMPUTER
from companion.mavlink_signing import load_signing_key
from companion.reacquire import ReacquireConfig
from companion.safety import SafetyConfig
from companion.target_state import TargetStateConfig
from companion.vehicle import LinkBackend, link_backend
from pvtpp.fieldchecks import require_in_range, require_non_negative, require_positive

__all__ = [
    "DEFAULT_PREDICTOR",
    "DEFAULT_TRACKER",
    "CameraConfig",
    "CompanionConfig",
    "ControlConfig",
    "FollowTargetConfig",
    "GcsConfig",
    "LockstepConfig",
    "LogConfig",
    "SigningConfig",
    "TrackingConfig",
    "VehicleLinkConfig",
    "lockstep_problem",
]

#: the shipped defaults (registry ids); see docs/companion.md
DEFAULT_TRACKER = "default"  # the trackers package's trained default (siamrpn-tiny today)
DEFAULT_PREDICTOR = "pvtpp-m"


@dataclass
class SigningConfig:
    """MAVLink 2 signing on the vehicle link (YAML key ``vehicle.signing``; off while ``key_file`` is empty).

    ``require_signed`` defaults to true: a configured key means the link is meant to be
    authenticated, and accepting unsigned messages would let anyone on the link command the
    companion; false signs what is sent but accepts (and counts) unsigned messages, for a
    migration where the autopilot does not sign yet.
    """

    key_file: str = ""  # 64 hex characters: the 32-byte secret
    link_id: int = 1
    require_signed: bool = True
    #: the config key errors name
    where: ClassVar[str] = "vehicle.signing"

    def __post_init__(self) -> None:
        require_in_range(self, "link_id", 0, 255, where=self.where)
        if self.key_file:
            load_signing_key(self.key_file)  # a missing or malformed key file is said at load

    @property
    def enabled(self) -> bool:
        return bool(self.key_file)


@dataclass
class FollowTargetConfig:
    enabled: bool = False
    system_id: int = 2  # FOLLOW_TARGET's own sysid (ArduPilot: FOLL_SYSID must match)
    rate_hz: float = 10.0


@dataclass
class VehicleLinkConfig:
    """The companion's MAVLink link to the autopilot (YAML key ``vehicle``).

    The URL picks the backend (:func:`companion.vehicle.link_backend`): pymavlink for
    ``udpin:HOST:PORT`` and the other pymavlink forms, MAVSDK for its own ``udpin://HOST:PORT``
    forms. ``backend`` left at ``auto`` follows the URL; ``pymavlink`` or ``mavsdk`` (the key
    older configs carry) chooses as it always did.
    """

    url: str = "udpin:0.0.0.0:14540"
    backend: Literal["auto", "pymavlink", "mavsdk"] = "auto"
    system_id: int = 1
    component_id: int = COMPONENT_ONBOARD_COMPUTER
    autopilot: Literal["auto", "px4", "ardupilot", "generic"] = "auto"
    engage: bool = True  # switch to OFFBOARD / GUIDED when tracking starts
    stream_before_mode: int = 10
    take_gimbal_control: bool = True
    follow_target: FollowTargetConfig = field(default_factory=FollowTargetConfig)
    # the autopilot's system id: telemetry and ACKs are read from it alone (0: learned from the
    # first autopilot heartbeat; pymavlink backend only: MAVSDK reads its first autopilot's system)
    autopilot_system_id: int = 0
    signing: SigningConfig = field(default_factory=SigningConfig)
    # a TIMESYNC request this often maps the autopilot's clock onto ours for telemetry stamps
    # (round trip / 2; 0: off, stamps by the smallest arrival - sent offset; pymavlink backend
    # only; never in lockstep, where the stamps are the simulator's clock)
    timesync_interval_s: float = 1.0

    def __post_init__(self) -> None:
        require_in_range(self, "autopilot_system_id", 0, 255, where="vehicle")
        require_non_negative(self, "timesync_interval_s", where="vehicle")
        self.link_backend()  # a MAVSDK URL with backend pymavlink is a config error, said at load
        if self.signing.enabled and self.link_backend() == "mavsdk":
            raise ValueError("vehicle.signing: MAVLink signing is supported on the pymavlink backend only")
        parse_serial(self.url, "vehicle.url")  # so is a bad serial baud (serial:/dev/ttyTHS1:921600)

    def link_backend(self) -> LinkBackend:
        """The backend that opens :attr:`url` (see the class docstring)."""
        return link_backend(self.url, self.backend)


@dataclass
class CameraConfig:
    """The camera (YAML key ``camera``): its URL (:func:`companion.sources.open_source`), how its
    frames are stamped, and where each frame's camera attitude comes from.

    ``attitude``: ``auto`` takes a frame header's attitude when the frame has one (the simulator)
    and builds it from the autopilot's ATTITUDE and the gimbal's GIMBAL_DEVICE_ATTITUDE_STATUS,
    interpolated to the frame's capture time, when it has none (a real camera;
    :mod:`companion.attitude`); ``header`` never builds one; ``telemetry`` always does, even over a
    header's attitude (its intrinsics and stamp are kept). The flight log's ``attitude_source``
    records say which was used.
    """

    url: str = "zenoh:"
    # capture stamps of zenoh frames (their header's time) and of OpenCV captures (device:, csi:,
    # gst:, rtsp://: the buffer time OpenCV gives, where it gives one): synced onto our clock,
    # taken as ours (sender; lockstep always), or arrival
    stamp: Literal["sender", "synced", "arrival"] = "synced"
    hfov_deg: float = 90.0  # intrinsics for sources whose frames carry none
    attitude: Literal["auto", "header", "telemetry"] = "auto"
    # cameras without exposure times (device:, csi:, gst:, rtsp://, http:// MJPEG): a frame is
    # stamped at its arrival (or its synced buffer time) minus this exposure-to-arrival delay
    # (from a sender buffer time: buffer-to-exposure), known to within the uncertainty
    exposure_delay_ms: float = 0.0
    exposure_delay_uncertainty_ms: float = 10.0

    def __post_init__(self) -> None:
        require_positive(self, "hfov_deg", where="camera")
        require_non_negative(self, "exposure_delay_ms", "exposure_delay_uncertainty_ms", where="camera")


@dataclass
class GcsSigningConfig(SigningConfig):
    """MAVLink 2 signing on the GCS's own link (``gcs.signing``; a GCS on ``gcs.url: vehicle``
    shares the vehicle link and its ``vehicle.signing``). The GCS's key may differ from the
    autopilot's; ``link_id`` is this link's own."""

    where: ClassVar[str] = "gcs.signing"


@dataclass
class GcsConfig:
    url: str = "udpout:127.0.0.1:14550"  # or "vehicle": share the autopilot link (GCS via its routing)
    enabled: bool = True
    component_id: int = COMPONENT_CAMERA
    camera_device_id: int = 0
    status_interval_s: float = 0.0  # until a GCS asks with SET_MESSAGE_INTERVAL
    signing: GcsSigningConfig = field(default_factory=GcsSigningConfig)

    def __post_init__(self) -> None:
        if self.signing.enabled and self.url == "vehicle":
            raise ValueError(
                "gcs.signing: the GCS shares the vehicle link (gcs.url: vehicle), which signs with vehicle.signing"
            )


@dataclass
class TrackingConfig:
    tracker: str = DEFAULT_TRACKER
    tracker_checkpoint: str | None = None
    # the tracker's own settings, the fields of its config_class (gt-noise: GtNoiseConfig's noise,
    # drift, dropouts; its seed defaults to tracking.seed)
    tracker_config: dict[str, Any] | None = None
    predictor: str = DEFAULT_PREDICTOR
    predictor_checkpoint: str | None = None
    # the predictor's own settings, the fields of its config_class (the ONNX predictors: the ONNX
    # Runtime providers and threads)
    predictor_config: dict[str, Any] | None = None
    # where the torch tracker and predictor run (pvtpp.devices): cuda is refused at start-up where
    # torch finds no CUDA device; auto is cuda where it does, else cpu. The ONNX exports pick the
    # GPU with their providers (tracker_config / predictor_config), not with this key
    device: Literal["cpu", "cuda", "auto"] = "cpu"
    fps: float = 30.0
    # a box scoring below this is no observation (the pipeline's low_score: the predictor coasts);
    # 0.15: the tiny network scores a car turning its side 0.19-0.28 at ~166 ms (0.2 lost turn90 there)
    min_score: float = 0.15
    latency: str = "measured"  # or "45ms" / a LATENCY_PROFILES id (emulated)
    seed: int = 0
    predictor_latency_ms: float = 0.0  # emulated predictor cost added to each result
    actuation_delay_s: float = 0.05  # when a setpoint takes effect after it is sent
    init_box_xywh: list[float] | None = None  # start tracking this box on the first frame
    init_from_ground_truth: bool = False  # simulation: start on the ground-truth box
    # a track command is TEMPORARILY_REJECTED when the newest frame is older than this
    max_frame_age_s: float = 1.0
    # predict in a camera-rotation-free frame (frames with attitude headers); not for "none",
    # which stays the plain latest tracker box, unless ego_motion_for_none (an ablation: the latest
    # box held still in the world and redrawn for each frame's camera attitude)
    ego_motion: bool = True
    ego_motion_for_none: bool = False
    # where a Siamese tracker searches each frame: pre-forecast | forecast | off (companion.pipeline.SEARCH_HINTS)
    search_hint: Literal["pre-forecast", "forecast", "off"] = "forecast"
    # predictor safety: a forecast that disagreed with the next tracker box is blended with it or
    # replaced by it (companion.forecast_guard; not for "none")
    forecast_guard: ForecastGuardConfig = field(default_factory=ForecastGuardConfig)
    # a target past the predictor's horizon (frames after its latest result: 12 for P_M) is
    # continued from the farthest forecast (extend), held there (hold) or the tracker box (companion.horizon)
    past_horizon: HorizonConfig = field(default_factory=HorizonConfig)
    # a learned predictor is given the kf filter's box at each result instead of the tracker's
    # (kf, measured in docs/missions.md) or the tracker's boxes as the paper's code (off)
    # (companion.input_filter; pvtpp bench keeps the paper's protocol)
    input_filter: Literal["off", "kf"] = "kf"
    # a tracker box that grows over the scene or jumps is refused and the tracker put back on the
    # last trusted box (companion.box_gate)
    box_gate: BoxGateConfig = field(default_factory=BoxGateConfig)
    # after LOST (the target, not the video) the tracker re-detects around the last box and the
    # track resumes on consistent evidence (companion.reacquire)
    reacquire: ReacquireConfig = field(default_factory=ReacquireConfig)
    # a box whose colours are no longer the target's (the median over the last boxes) is no
    # observation: the tracker has left the car for a tree's canopy (companion.appearance)
    appearance_watch: AppearanceWatchConfig = field(default_factory=AppearanceWatchConfig)

    def __post_init__(self) -> None:
        require_positive(self, "max_frame_age_s", "fps", where="tracking")
        require_non_negative(self, "predictor_latency_ms", "actuation_delay_s", where="tracking")
        require_in_range(self, "min_score", 0.0, 1.0, where="tracking")


@dataclass
class ControlConfig:
    rate_hz: float = 20.0  # setpoint stream (>= 10 Hz)
    loop_hz: float = 100.0  # real-time step rate
    gimbal: GimbalConfig = field(default_factory=GimbalConfig)
    follow: FollowConfig = field(default_factory=FollowConfig)
    # the target's ground position and velocity (companion.target_state), for the follower's
    # world feed-forward and the gimbal's slew while coasting
    target_state: TargetStateConfig = field(default_factory=TargetStateConfig)
    # while the target is searched for after LOST (tracking.reacquire): "hold" (zero velocity,
    # gimbal held) or "predicted" (gimbal and vehicle steered onto the world-frame target's
    # predicted position, companion.target_state.predict_through_gap; a hold where there is none)
    while_searching: Literal["hold", "predicted"] = "hold"

    def __post_init__(self) -> None:
        require_positive(self, "rate_hz", "loop_hz", where="control")
        if self.rate_hz < 10.0:
            raise ValueError(f"control.rate_hz must be >= 10 (autopilots want >= 10 Hz), got {self.rate_hz}")
        if self.loop_hz < self.rate_hz:
            raise ValueError(f"control.loop_hz ({self.loop_hz}) must be >= control.rate_hz ({self.rate_hz})")


@dataclass
class LogConfig:
    path: str = "out/companion/flight.jsonl"
    fsync: bool = False
    ground_truth: bool = True  # live CLE from the sim's ground-truth key (zenoh cameras)


@dataclass
class LockstepConfig:
    enabled: bool = False
    participant: str = "companion"
    participant_id: int = 1
    timeout_s: float = 30.0
    wait_ground_truth: bool = True  # one GroundTruth per frame before each tick is handled
    #: wall seconds to wait for the simulator's lockstep to come up (it may start after us)
    start_timeout_s: float = 120.0

    def __post_init__(self) -> None:
        require_positive(self, "start_timeout_s", where="lockstep")


@dataclass
class CompanionConfig:
    vehicle: VehicleLinkConfig = field(default_factory=VehicleLinkConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    gcs: GcsConfig = field(default_factory=GcsConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    log: LogConfig = field(default_factory=LogConfig)
    lockstep: LockstepConfig = field(default_factory=LockstepConfig)
    namespace: str = "pvtpp"

    def __post_init__(self) -> None:
        problem = lockstep_problem(self)
        if problem is not None:
            raise ValueError(problem)
        # the frame watchdog must not fire between two frames of a camera running as configured
        period_s = 1.0 / self.tracking.fps
        if self.safety.frame_timeout_s < 2.0 * period_s:
            raise ValueError(
                f"safety.frame_timeout_s ({self.safety.frame_timeout_s:g} s) must cover at least two frame "
                f"periods at tracking.fps {self.tracking.fps:g} ({2.0 * period_s:g} s)"
            )


def lockstep_problem(config: CompanionConfig) -> str | None:
    """Why this configuration cannot run in lockstep (None: it can, or lockstep is off)."""
    vc = config.vehicle
    if config.lockstep.enabled and vc.link_backend() == "mavsdk":
        from companion.vehicle.mavsdk_link import LOCKSTEP_UNSUPPORTED

        return (
            f"lockstep.enabled with the mavsdk vehicle backend (vehicle.url {vc.url!r}, "
            f"vehicle.backend {vc.backend}): {LOCKSTEP_UNSUPPORTED}"
        )
    return None
