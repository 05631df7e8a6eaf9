"""The learned PVT++ predictors: ``pvtpp-m`` (motion), ``pvtpp-v`` (visual), ``pvtpp-mv`` (joint).

Each wraps a network from :mod:`pvtpp.models.predictors` (its kind registered in
:mod:`pvtpp.registries`: network, checkpoint kind, training actor) with the parts that live outside it:
the tracker history, the k × 8 motion input, the relative motion factor, the box conversion and
the schedule (:class:`ScheduleConfig`). One forward pass gives the forecasts for offsets 1…N after
the latest processed frame; fractional offsets (``predict_at_time``) interpolate linearly between
neighbouring heads in motion space (offset 0 is the latest box itself).

How the motions are taken from the tracker's outputs (``motion_convention``):

* ``official`` (the official ``SiamRPNTracker_f._update_delta``): the frame-0 centre is the
  tracker's ``x + (w - 1) / 2``; each later motion is the tracker's pre-clip step, its centre shift
  from the previous (clipped) state ``d`` and its size ``s_pre``, normalised by
  ``last = s - (s_pre - s_prev)`` (``s``: the clipped size): ``[d / last, log(s / last)]``. Without
  clipping (or for a tracker that reports no :attr:`~pvtpp.types.TrackResult.unclipped_box`) this
  is :func:`~pvtpp.predictors.motion_factor.box_motion` of the output boxes.
* ``project`` (the convention the shipped weights were trained and measured with): every centre,
  frame 0's too, is ``x + w / 2``, and the motions come from the clipped output boxes.

A checkpoint records its convention (``motion_convention``; ``pvtpp train`` writes ``official``); a
project checkpoint without the field is ``project``, an official release ``official``.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from pvtpp.fieldchecks import at_least, positive
from pvtpp.predictors.base import Predictor, official_target_offsets
from pvtpp.predictors.motion_factor import apply_motion, box_motion, motion_input
from pvtpp.registries import learned_kind
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.types import Box, Prediction, PredictionSource, TrackResult

__all__ = [
    "MOTION_CONVENTIONS",
    "JointPredictor",
    "LearnedPredictor",
    "MotionPredictor",
    "MotionPredictorV2",
    "ScheduleConfig",
    "VisualPredictor",
    "official_motion",
]

log = logging.getLogger(__name__)

#: tolerance of the newest-frame rule: an output done at a frame's show time (to float rounding) sees it
_FRAME_EPS = 1e-6

DEFAULT_MOTION_CHECKPOINT = Path(__file__).parent / "weights" / "pvtpp_m.pt"
#: ``pvtpp-m-v2``: the shipped P_M fine-tuned on closed-loop flights too (``weights/pvtpp_m_v2.yaml``)
DEFAULT_MOTION_V2_CHECKPOINT = Path(__file__).parent / "weights" / "pvtpp_m_v2.pt"
#: trained on the default tracker's (siamrpn-tiny-v1) features: use them with that tracker
DEFAULT_VISUAL_CHECKPOINT = Path(__file__).parent / "weights" / "pvtpp_v.pt"
DEFAULT_JOINT_CHECKPOINT = Path(__file__).parent / "weights" / "pvtpp_mv.pt"

#: how motions are taken from tracker outputs (see the module docstring); the first is the default
MOTION_CONVENTIONS = ("official", "project")


def official_motion(prev_cxcywh: np.ndarray, box: Box, unclipped: Box | None) -> np.ndarray:
    """The official tracker's motion (``_update_delta``) from its previous state ``prev`` (centre
    form) to the clipped output ``box``, from the pre-clip ``unclipped`` box where there is one.
    A normaliser ``last`` that is not positive (a pre-clip size far beyond the clip) is replaced by
    the previous size."""
    prev = np.asarray(prev_cxcywh, dtype=np.float64)
    cur = np.asarray(box.to_center(), dtype=np.float64)
    pre = cur if unclipped is None else np.asarray(unclipped.to_center(), dtype=np.float64)
    last = cur[2:] - (pre[2:] - prev[2:])
    last = np.where(last > 0, last, prev[2:])
    return np.concatenate([(pre[:2] - prev[:2]) / last, np.log(cur[2:] / last)])


@dataclass(frozen=True)
class ScheduleConfig:
    """When a learned predictor forecasts, and how far.

    ``min_motions``: motions (tracker outputs after the init box) needed first; the official
    on-board script needs more than 3 tracked frames, i.e. 3 motions.
    ``max_gap_frames``: the largest gap bridged, in frames from the latest processed frame to the
    frame the tracker processes next (the newest frame shown when the latest output was done,
    at least the next one: the official ``fidx - last_fidx``, ``onboard/test_rt_f.py``); None means
    ``N - 1`` (the official rule: gap < N).
    ``max_offset_frames``: the farthest target offset; None means N (the last head). Targets beyond
    it, and all targets when a rule above fails, get the latest tracker box.
    ``targets``: which offsets within that are forecast: ``heads`` (the default: every offset
    ``0 < d <= max_offset``, so that the frames already shown when the forecasts are ready get one
    too, which the e-LAE σ sweep scores; the official code pairs forecasts at σ = 0 only) or
    ``official`` (the official "dynamic" offsets ``gap … min(2·gap + 2, N)``,
    :func:`pvtpp.predictors.base.official_target_offsets`, fractional offsets between them).
    ``pad``: how missing motions are filled when fewer than k exist (``replicate`` the earliest, as
    the official motion and visual predictors do, or ``zeros``, as the joint one does).
    """

    min_motions: int = 3
    max_gap_frames: int | None = None
    max_offset_frames: float | None = None
    pad: Literal["replicate", "zeros"] = "replicate"
    targets: Literal["heads", "official"] = "heads"

    def __post_init__(self) -> None:
        at_least("min_motions", self.min_motions, 1)
        if self.max_gap_frames is not None:
            at_least("max_gap_frames", self.max_gap_frames, 1)
        if self.max_offset_frames is not None:
            positive("max_offset_frames", self.max_offset_frames)
        if self.pad not in ("replicate", "zeros"):
            raise ValueError(f"pad must be 'replicate' or 'zeros', got {self.pad!r}")
        if self.targets not in ("heads", "official"):
            raise ValueError(f"targets must be 'heads' or 'official', got {self.targets!r}")


def _as_tensor(x: Any, where: str, dims: int) -> Any:
    import torch

    t = torch.as_tensor(x, dtype=torch.float32)
    if t.dim() == dims + 1 and t.shape[0] == 1:
        t = t[0]
    if t.dim() != dims:
        raise ValueError(f"{where}: expected a (1×){dims}-D feature, got shape {tuple(t.shape)}")
    if not bool(torch.isfinite(t).all()):
        raise ValueError(f"{where}: feature contains NaN or infinite values")
    return t


class LearnedPredictor(Predictor):
    """Shared machinery of the learned predictors; subclasses define :meth:`_raw_output`."""

    kind: ClassVar[str] = ""
    #: True: without the shipped ``default_checkpoint`` file, a randomly initialised network (with
    #: a warning) instead of an error
    weights_optional: ClassVar[bool] = False
    runs_on_torch_device: ClassVar[bool] = True

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """A subclass's registry id (``name``) and whether it reads the tracker's features come
        from its kind's registration (:mod:`pvtpp.registries`), not a second declaration."""
        super().__init_subclass__(**kwargs)
        if cls.kind:
            spec = learned_kind(cls.kind)
            if "name" not in cls.__dict__:  # another runtime of the kind names itself (pvtpp-m-onnx)
                cls.name = spec.predictor_id
            cls.requires_features = spec.uses_visual_features

    def __init__(
        self,
        fps: float = 30.0,
        checkpoint: str | Path | None = None,
        network: Any = None,
        schedule: ScheduleConfig | None = None,
        motion_factor: bool = True,
        device: str = "cpu",
        fast_path: bool = True,
        motion_convention: str | None = None,
    ) -> None:
        super().__init__(fps)
        from pvtpp.predictors.loading import torch_available

        convention = motion_convention
        self.fast_path = fast_path
        self._fused: Any = None
        if torch_available():
            import torch

            self.device = torch.device(device)
        else:  # pvtpp-m's NumPy runtime (an .npz beside the checkpoint; pvtpp.predictors.loading)
            self.device = device
        self.motion_factor = motion_factor
        self.checkpoint_path: Path | None = None
        if network is None:
            checkpoint = checkpoint if checkpoint is not None else self._default_checkpoint()
            if checkpoint is None:
                log.warning("%s: no checkpoint given, using a randomly initialised network", self.name)
                network = self._build_default_network()
            else:
                from pvtpp.predictors.loading import read_predictor_checkpoint

                loaded = read_predictor_checkpoint(checkpoint, expect_kind=self.kind)
                network = loaded.network
                self.motion_factor = loaded.motion_factor
                convention = convention or loaded.motion_convention
                if schedule is None and loaded.schedule is not None:
                    schedule = loaded.schedule
                self.checkpoint_path = Path(checkpoint)
        convention = convention or MOTION_CONVENTIONS[0]
        if convention not in MOTION_CONVENTIONS:
            raise ValueError(f"motion_convention must be one of {MOTION_CONVENTIONS}, got {convention!r}")
        #: ``official`` or ``project`` (module docstring)
        self.motion_convention = convention
        self.network = network.to(self.device).eval()
        self.num_heads = int(network.num_output)
        self.k = int(network.num_input)
        self.schedule = schedule or ScheduleConfig(pad=learned_kind(self.kind).pad)
        self._frames: deque[int] = deque(maxlen=self.k + 1)
        self._boxes: deque[np.ndarray] = deque(maxlen=self.k + 1)
        self._motions: deque[np.ndarray] = deque(maxlen=self.k)  # official convention
        self._state: np.ndarray | None = None  # the official tracker's centre / size (cx, cy, w, h)
        self._search: deque[Any] = deque(maxlen=self.k)
        self._template: Any = None
        self._n_motions = 0
        self._box: Box | None = None
        self._t_s = float("nan")
        self._cache: tuple[int, np.ndarray] | None = None

    # ----- construction hooks ----------------------------------------------------------------------
    def _default_checkpoint(self) -> Path | None:
        path = self.default_checkpoint
        if path is not None and self.weights_optional and not path.exists():
            return None
        return path

    def _build_default_network(self) -> Any:
        return learned_kind(self.kind).network_class()()

    # ----- contract ------------------------------------------------------------------------------------
    def reset(
        self, init_box: Box, frame_index: int = 0, image_size_px: tuple[int, int] | None = None
    ) -> None:
        self._box = init_box.validated("init_box")
        self._frames.clear()
        self._boxes.clear()
        self._search.clear()
        self._template = None
        self._frames.append(int(frame_index))
        self._boxes.append(np.asarray(self._box.to_center(), dtype=np.float64))
        self._motions.clear()
        b = self._box
        self._state = np.array([b.x_px + (b.w_px - 1) / 2, b.y_px + (b.h_px - 1) / 2, b.w_px, b.h_px])
        self._n_motions = 0
        self._t_s = float("nan")
        self._cache = None

    def update(self, result: TrackResult, features: TrackerFeatures | None = None) -> None:
        if self._box is None:
            raise RuntimeError("update() before reset()")
        box = result.box.validated(f"tracker box of frame {result.frame_index}")
        if result.frame_index <= self._frames[-1]:
            raise ValueError(f"frame {result.frame_index} is not after the latest frame {self._frames[-1]}")
        if self.requires_features:
            self._take_features(result.frame_index, features)
        self._frames.append(result.frame_index)
        self._boxes.append(np.asarray(box.to_center(), dtype=np.float64))
        if self.motion_convention == "official":
            assert self._state is not None
            self._motions.append(official_motion(self._state, box, result.unclipped_box))
            self._state = self._boxes[-1]
        self._box = box
        self._t_s = result.t_done_s
        self._n_motions += 1
        self._cache = None

    def _take_features(self, frame_index: int, features: TrackerFeatures | None) -> None:
        where = f"{self.name}: features of frame {frame_index}"
        if features is None or features.search is None:
            raise ValueError(f"{where}: this predictor needs the tracker's template and search features")
        if features.template is not None:
            self._template = self._feature(features.template, f"{where} (template)")
        if self._template is None:
            raise ValueError(f"{where}: no template feature was ever given")
        self._search.append(self._feature(features.search, f"{where} (search)"))

    def _feature(self, x: Any, where: str) -> Any:
        """One C×H×W feature as the network takes it (a torch tensor on :attr:`device`)."""
        return _as_tensor(x, where, 3).to(self.device)

    def next_frame(self) -> int:
        """The frame the tracker processes next: the newest frame shown when the latest output was
        done (frame ``f`` is shown at ``f / fps``), at least the one after the latest processed
        frame (a tracker faster than the frame rate waits for it)."""
        latest = self._frames[-1]
        t = self._t_s * self.fps
        if not math.isfinite(t):
            return latest + 1
        return max(latest + 1, math.floor(t + _FRAME_EPS))

    def gap_frames(self) -> int:
        """The official gap ``fidx - last_fidx``: from the latest processed frame to :meth:`next_frame`."""
        return self.next_frame() - self._frames[-1]

    def _bridgeable(self) -> bool:
        if self._n_motions < self.schedule.min_motions:
            return False
        max_gap = self.schedule.max_gap_frames or (self.num_heads - 1)
        return self.gap_frames() <= max_gap

    def _offset_range(self) -> tuple[float, float]:
        """The smallest and the largest target offset that get a forecast (an offset must also be > 0;
        see ``ScheduleConfig.targets``)."""
        max_offset = self.schedule.max_offset_frames or float(self.num_heads)
        max_offset = min(max_offset, float(self.num_heads))
        if self.schedule.targets == "official":
            offsets = official_target_offsets(self.gap_frames(), self.num_heads)
            if not offsets:
                return (math.inf, -math.inf)
            return (float(offsets[0]), min(float(offsets[-1]), max_offset))
        return (0.0, max_offset)

    def horizon_frames(self) -> float | None:
        """The largest offset forecast now (``ScheduleConfig``'s rules); 0 before the first
        forecast can be made or while a gap is not bridged."""
        if self._box is None or not self._bridgeable():
            return 0.0
        lo, hi = self._offset_range()
        return hi if hi >= lo else 0.0

    def motion_array(self) -> tuple[np.ndarray, np.ndarray]:
        """The current network input (k×8, float32) and motion factor (4,), with padding applied."""
        frames = np.asarray(self._frames, dtype=np.float64)
        if self.motion_convention == "official":
            motions = np.stack(self._motions) if self._motions else np.zeros((0, 4))
        else:
            boxes = np.stack(self._boxes)
            motions = box_motion(boxes[:-1], boxes[1:])
        gaps = np.diff(frames)
        n = len(gaps)
        x = np.zeros((self.k, 8), dtype=np.float64)
        x[self.k - n :] = motion_input(motions[-self.k :], gaps[-self.k :])
        if n < self.k and self.schedule.pad == "replicate":
            x[: self.k - n] = x[self.k - n]
        # the motion factor is the mean over the k (padded) steps of |m / gap|
        scale = np.abs(x[:, 4:]).mean(axis=0)
        return x.astype(np.float32), scale

    def _padded_search(self) -> list[Any]:
        """The k newest search features, oldest first, padded at the front by :attr:`schedule`'s rule."""
        items = list(self._search)
        if len(items) < self.k:
            pad = items[0] if self.schedule.pad == "replicate" else self._zeros_like(items[0])
            items = [pad] * (self.k - len(items)) + items
        return items

    @staticmethod
    def _zeros_like(x: Any) -> Any:
        import torch

        return torch.zeros_like(x)

    def _search_stack(self) -> Any:
        import torch

        return torch.stack(self._padded_search(), dim=0).unsqueeze(0)

    def _raw_output(self, motion: Any) -> Any:
        raise NotImplementedError

    def use_device(self, device: str) -> None:
        import torch

        self.device = torch.device(device)
        self.network = self.network.to(self.device)
        self._fused = None  # the NumPy fast path runs for a network on the CPU only

    def raw_numpy(self, x: np.ndarray) -> np.ndarray:
        """The network's raw output (N×4, float64) for one k×8 motion input, through the module."""
        import torch

        with torch.no_grad():
            raw = self._raw_output(torch.from_numpy(x).unsqueeze(0).to(self.device))[0]
        return raw.detach().cpu().double().numpy()

    def forecast_motions(self) -> np.ndarray:
        """The predicted motions (N×4) from the latest box for offsets 1…N."""
        if self._cache is not None and self._cache[0] == self._frames[-1]:
            return self._cache[1]
        x, scale = self.motion_array()
        out = self.raw_numpy(x)
        if self.motion_factor:
            out = out * scale[None, :]
        self._cache = (self._frames[-1], out)
        return out

    def predict(self, target_frames: Sequence[float]) -> list[Prediction]:
        if self._box is None:
            raise RuntimeError("predict() before reset()")
        latest = self._frames[-1]
        fallback = PredictionSource.INIT if self._n_motions == 0 else PredictionSource.TRACKER
        ok = self._bridgeable()
        lo_offset, max_offset = self._offset_range() if ok else (0.0, 0.0)
        motions = self.forecast_motions() if ok and target_frames else None
        out = []
        for target in target_frames:
            target = float(target)
            d = target - latest
            if motions is None or not (0.0 < d <= max_offset and d >= lo_offset):
                out.append(Prediction(target, self._box, fallback, latest, self._t_s))
                continue
            lo = math.floor(d)
            frac = d - lo
            m_lo = motions[lo - 1] if lo >= 1 else np.zeros(4)
            m = m_lo if frac == 0.0 else (1.0 - frac) * m_lo + frac * motions[lo]
            cx, cy, w, h = apply_motion(self._boxes[-1], m)
            box = Box.from_center((cx, cy, w, h))
            if not box.is_valid():
                out.append(Prediction(target, self._box, fallback, latest, self._t_s))
                continue
            out.append(Prediction(target, box, PredictionSource.PREDICTOR, latest, self._t_s))
        return out


class MotionPredictor(LearnedPredictor):
    """``pvtpp-m``: motion-only P_M. Defaults to the shipped ``weights/pvtpp_m.pt``.

    With ``fast_path`` (the default) an eval-mode ``MotionPredictorNet`` on the CPU is evaluated by
    :class:`pvtpp.models.fused.FusedMotionNet` (float32 NumPy, BatchNorm folded; the same numbers
    to float32 rounding, several times faster at batch 1), re-derived from ``network`` whenever the
    module or its tensors change. A network in training mode, on another device or of another
    class goes through the module.
    """

    kind = "motion"
    default_checkpoint = DEFAULT_MOTION_CHECKPOINT

    def _raw_output(self, motion: Any) -> Any:
        return self.network(motion)

    def fused_network(self) -> Any:
        """The fused evaluation of ``network`` (current), or None where the module must run."""
        from pvtpp.models.fused import FusedMotionNet

        net = self.network
        if isinstance(net, FusedMotionNet):
            return net  # already the fused weights (from an .npz, no torch module behind them)
        from pvtpp.models.predictors import MotionPredictorNet

        if not self.fast_path or net.training or self.device.type != "cpu":
            return None
        if type(net) is not MotionPredictorNet:
            return None
        if self._fused is None or not self._fused.matches(net):
            self._fused = FusedMotionNet.from_module(net)
        return self._fused

    def raw_numpy(self, x: np.ndarray) -> np.ndarray:
        fused = self.fused_network()
        if fused is None:
            return super().raw_numpy(x)
        return fused(x).astype(np.float64)


class MotionPredictorV2(MotionPredictor):
    """``pvtpp-m-v2``: ``pvtpp-m`` fine-tuned on closed-loop flights as well (the target in the
    stabilised view, the flights' strides and tracker errors: ``weights/pvtpp_m_v2.yaml``).
    Defaults to the shipped ``weights/pvtpp_m_v2.pt``."""

    name = "pvtpp-m-v2"
    default_checkpoint = DEFAULT_MOTION_V2_CHECKPOINT


class VisualPredictor(LearnedPredictor):
    """``pvtpp-v``: visual P_V, fed the tracker's template and search features. Defaults to the
    shipped ``weights/pvtpp_v.pt`` (trained on the default tracker's features)."""

    kind = "visual"
    default_checkpoint = DEFAULT_VISUAL_CHECKPOINT
    weights_optional = True

    def _raw_output(self, motion: Any) -> Any:
        return self.network(self._template.unsqueeze(0), self._search_stack())


class JointPredictor(LearnedPredictor):
    """``pvtpp-mv``: joint P_MV (motion and visual cues, late fusion). Defaults to the shipped
    ``weights/pvtpp_mv.pt`` (trained on the default tracker's features)."""

    kind = "joint"
    default_checkpoint = DEFAULT_JOINT_CHECKPOINT
    weights_optional = True

    def _raw_output(self, motion: Any) -> Any:
        return self.network(motion, self._template.unsqueeze(0), self._search_stack())
