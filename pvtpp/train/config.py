"""The training configuration (YAML -> dataclasses via :mod:`pvtpp.config`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pvtpp.fieldchecks import require_in_range, require_positive
from pvtpp.train.trajectories import TrajectoryConfig

__all__ = [
    "KALMAN",
    "KALMAN_JOINT",
    "DataConfig",
    "FlightLogsSection",
    "LossConfig",
    "MixSource",
    "NetConfig",
    "OptimConfig",
    "SamplingSection",
    "SyntheticSection",
    "TrainConfig",
]


#: ``net.kind`` of the learnable Kalman filter (KF†), the one trained model that is not a network
KALMAN = "kalman"
#: ``net.kind`` of KF‡: the learnable KF trained jointly with the tracker (:mod:`pvtpp.train.kalman_joint`)
KALMAN_JOINT = "kalman-joint"


@dataclass(frozen=True)
class NetConfig:
    """Which model to train: a registered learned kind (``motion``, ``visual``, ``joint``: see
    :mod:`pvtpp.predictors.kinds`), the learnable KF (``kalman``, KF†) or the learnable KF
    trained jointly with a tracker (``kalman-joint``, KF‡; needs ``features: tracker``)."""

    kind: str = "motion"
    hidden_1: int = 64
    hidden_2: int = 32
    hidden_3: int = 32
    num_input: int = 3
    num_output: int = 3
    dwconv_k: int = 3
    dwconv_id: int = 256
    dwconv_hd: int = 64
    motion_factor: bool = True  # false: predict raw motion (the paper's ablation)
    #: the inference schedule's targets written into the checkpoint (``ScheduleConfig.targets``):
    #: ``heads`` (every offset up to N) or ``official`` (the official offsets gap … min(2·gap + 2, N))
    schedule_targets: str = "heads"
    #: how the predictor takes motions from tracker outputs at run time, written into the checkpoint
    #: (``pvtpp.predictors.learned``: ``official`` or ``project``, the convention of the first shipped
    #: P_M; training itself reads ground-truth boxes, which no convention changes)
    motion_convention: str = "official"

    def __post_init__(self) -> None:
        from pvtpp.predictors.learned import MOTION_CONVENTIONS
        from pvtpp.registries import LEARNED_KINDS

        if self.motion_convention not in MOTION_CONVENTIONS:
            raise ValueError(
                f"net.motion_convention must be one of {MOTION_CONVENTIONS}, got {self.motion_convention!r}"
            )
        if self.schedule_targets not in ("heads", "official"):
            raise ValueError(
                f"net.schedule_targets must be 'heads' or 'official', got {self.schedule_targets!r}"
            )
        if self.kind not in (KALMAN, KALMAN_JOINT) and self.kind not in LEARNED_KINDS:
            known = ", ".join(repr(k) for k in (*LEARNED_KINDS, KALMAN, KALMAN_JOINT))
            raise ValueError(f"net.kind must be one of {known}, got {self.kind!r}")

    def network_kwargs(self) -> dict[str, int]:
        """The network constructor's arguments (the kind's ``net_args``, in its order)."""
        from pvtpp.registries import learned_kind

        return {name: getattr(self, name) for name in learned_kind(self.kind).net_args}


@dataclass(frozen=True)
class SamplingSection:
    latency_frames: int = 3
    jitter_frames: int = 1
    template_range_frames: int = 100
    samples_per_epoch: int = 10000
    input_noise: float = 0.0  # tracker-like noise on input boxes: centre std (x size), log-size std
    input_noise_prob: float = 1.0  # fraction of the samples that get the input noise
    #: the noised input boxes centre the search crops; false: the ground truth does (the noise
    #: stays on the motion inputs), which ``data.feature_cache`` needs
    noise_crops: bool = True


@dataclass(frozen=True)
class SyntheticSection:
    """The project's synthetic sequences (:mod:`pvtpp.data.synthetic`), ground-truth boxes only."""

    n_sequences: int = 200
    n_frames: int = 300


#: ``data.source`` (and a ``data.mix`` entry's)
Source = Literal["synthetic", "smooth", "pysot-json", "got10k", "lasot", "vid", "flight-logs"]


@dataclass(frozen=True)
class FlightLogsSection:
    """How ``flight-logs`` trajectories are read (:mod:`pvtpp.train.flight_logs`).

    ``latency_schedule``: a sample's stride is drawn from the flights' own result strides (else
    ``sampling.latency_frames`` ± ``jitter_frames``); ``tracker_noise``: a noised sample's input
    boxes get the logged tracker's errors against the ground truth (else ``sampling.input_noise``);
    residuals with a centre error over ``max_residual_sizes`` box sizes (a lock on something else)
    are left out."""

    latency_schedule: bool = True
    tracker_noise: bool = True
    max_residual_sizes: float = 1.0

    def __post_init__(self) -> None:
        require_positive(self, "max_residual_sizes", where="data.flight_logs")


@dataclass(frozen=True)
class MixSource:
    """Another source mixed into ``data.source``: ``weight`` is its share of the samples (the main
    source gets what the mix leaves); ``path`` as ``data.path``. The sections of ``data``
    (``synthetic``, ``smooth``, ``flight_logs``) and its seed apply to it too."""

    source: Source
    path: str = ""
    weight: float = 0.5

    def __post_init__(self) -> None:
        require_positive(self, "weight", where="data.mix")
        require_in_range(self, "weight", 0.0, 1.0, hi_open=True, where="data.mix")


@dataclass(frozen=True)
class DataConfig:
    """Where the trajectories come from.

    ``synthetic``: the project's seeded synthetic sequences (``pvtpp.data.synthetic``);
    ``smooth``: the smoother seeded trajectories of :mod:`pvtpp.train.trajectories`;
    ``pysot-json``: a PySOT ``train.json``; ``got10k`` / ``lasot`` / ``vid``: the raw folder layouts
    (``path`` is the file or dataset root; with their images for ``features: tracker``); ``flight-logs``: mission run folders (``path``: one, or a
    folder searched for them; :mod:`pvtpp.train.flight_logs`, read as ``flight_logs`` says).
    ``mix``: more sources with their share of the samples (:class:`MixSource`). ``smooth_extra`` smooth trajectories are added to any
    source. ``feature_cache``: a folder for the frozen backbone's features of visual training
    (:mod:`pvtpp.train.feature_cache`; built on first use, one sub-folder per tracker checkpoint
    and data config), stored as ``feature_cache_dtype`` (``features: tracker-encoded`` caches the
    frozen neck's and the predictor's first layers' outputs instead).
    """

    source: Source = "synthetic"
    path: str = ""
    seed: int = 1
    synthetic: SyntheticSection = field(default_factory=SyntheticSection)
    smooth: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    smooth_extra: int = 0
    feature_cache: str = ""
    feature_cache_dtype: Literal["float16", "float32"] = "float16"
    flight_logs: FlightLogsSection = field(default_factory=FlightLogsSection)
    mix: list[MixSource] = field(default_factory=list)

    def __post_init__(self) -> None:
        share = sum(m.weight for m in self.mix)
        if share >= 1.0:
            raise ValueError(
                f"data.mix: the weights sum to {share:g}; they must leave data.source a share (< 1)"
            )


@dataclass(frozen=True)
class OptimConfig:
    """AdamW with step decay; official P_M: lr 0.01, ×0.1 at epochs 15, 30, 40, 50, 80 of 100."""

    epochs: int = 100
    batch_size: int = 128
    lr: float = 0.01
    weight_decay: float = 1e-4
    grad_clip: float = 10.0
    decay_epochs: list[int] = field(default_factory=lambda: [15, 30, 40, 50, 80])
    decay_factor: float = 0.1
    #: joint training with a tracker (P_V / P_MV, ``features: tracker``): the neck's learning rate
    #: (0 freezes it) and the RPN head's (trained only with the RPN losses, ``loss.rpn_cls/rpn_loc``)
    neck_lr: float = 1e-4
    head_lr: float = 1e-5


@dataclass(frozen=True)
class LossConfig:
    """Loss weights: P_MV's decoders (motion, visual, joint), the auxiliary branch, and the
    tracker's RPN losses in joint training (``features: tracker``; official 1.0 · cls + 1.2 · loc;
    both 0 leaves the RPN head frozen and out of the loss)."""

    motion: float = 0.1
    visual: float = 0.1
    joint: float = 1.0
    auxiliary: float = 0.09
    rpn_cls: float = 1.0
    rpn_loc: float = 1.2


@dataclass(frozen=True)
class TrainConfig:
    net: NetConfig = field(default_factory=NetConfig)
    sampling: SamplingSection = field(default_factory=SamplingSection)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    #: P_V / P_MV feature source: seeded random tensors, or crops through a tracker's backbone + neck;
    #: ``tracker-encoded``: those with the neck frozen, through the predictor's first layers
    #: (``conv_kernel``, ``conv_search``) as initialised, which then stay frozen, cached in
    #: ``data.feature_cache`` (:class:`~pvtpp.train.feature_cache.EncodedFeatureSource`)
    features: Literal["random", "tracker", "tracker-encoded"] = "random"
    tracker: str = "siamrpn-mobilev2-v1"  # registry id (features: tracker)
    tracker_checkpoint: str = ""
    #: warm start: a predictor checkpoint (project or official) whose network initialises this one;
    #: the same kind and sizes load as they are, a motion network into a joint one goes through
    #: ``pvtpp.models.predictors.joint_from_motion`` (P_MV starts as that P_M). Relative paths are
    #: taken from the working directory.
    init_checkpoint: str = ""
    seed: int = 123456
    threads: int = 1
