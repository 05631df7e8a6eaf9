"""The online, any-speed runner: a tracker (and optionally a predictor) on a sequence in world time.

Frame ``f`` is shown at ``f / fps``. Frame 0 is the init frame (the tracker gets the ground-truth
box). Whenever the tracker is free it takes the newest frame shown and skips the ones it missed
(:func:`pvtpp.schedule.pick_newest`, the rule the companion's pipeline uses too); a tracker
faster than the frame rate waits for the next frame (the official simulated loop hangs in
that case; this one does not). With a predictor, after every tracker output the predictor is
updated and forecasts the frames up to the expected next output (:func:`pvtpp.schedule.forecast_targets`,
the companion's rule too); its compute time sits on the same
timeline (serially, as onboard), so the next frame is grabbed only after it finishes. Forecasts a
predictor returns with ``source=TRACKER`` (it could not bridge the gap) are not stored: the pairing
falls back to the raw outputs there (their number is in the raw file's ``meta``).

Two timings:

* :class:`MeasuredTiming`: real compute on this machine, timed with an injected clock
  (``MonotonicClock`` in the CLI); waiting for a frame really waits;
* :class:`EmulatedTiming`: per-call latency drawn from a :class:`LatencyProfile` on a
  :class:`VirtualClock` (integer ns), so a run is bit-for-bit the same on every machine for the
  same seed.

Trackers that declare ``needs_frame_index`` (the ``gt-noise`` oracle) are told the index of each
frame through ``set_frame_index`` before ``init`` / ``track``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol, TypeVar

import numpy as np

from pvtpp.bench.latency import LatencyProfile, LatencySampler
from pvtpp.bench.rawio import write_raw_jsonl
from pvtpp.clock import Clock, VirtualClock
from pvtpp.data.base import Dataset, Sequence
from pvtpp.fieldchecks import at_least, require_positive
from pvtpp.predictors.base import Predictor
from pvtpp.records.official import write_official_pickle
from pvtpp.records.raw import RawSequence
from pvtpp.schedule import NS, FrameGrid, forecast_targets, pick_newest
from pvtpp.trackers.base import Tracker
from pvtpp.types import Box, Prediction, PredictionSource, TrackResult

__all__ = [
    "EmulatedTiming",
    "MeasuredTiming",
    "OnlineRunner",
    "RunConfig",
    "Timing",
    "predictor_factory_for",
    "run_dataset",
    "sequence_seed",
    "tracker_factory_for",
]

log = logging.getLogger(__name__)

T = TypeVar("T")
Role = Literal["init", "track", "predictor"]


class Timing(Protocol):
    """How the runner's timeline advances."""

    def start(self, seed: list[int]) -> None: ...

    def now_ns(self) -> int: ...

    def wait_until_ns(self, t_ns: int) -> None: ...

    def run(self, role: Role, fn: Callable[[], T]) -> tuple[T, int, int]:
        """Call ``fn``; return its value and the start and end times (ns) on the timeline."""
        ...


class EmulatedTiming:
    """Latency from a profile, on a virtual clock; ``fn`` runs but its real duration is ignored."""

    def __init__(self, profile: LatencyProfile) -> None:
        self.profile = profile
        self._clock = VirtualClock()
        self._sampler: LatencySampler | None = None

    def start(self, seed: list[int]) -> None:
        self._clock = VirtualClock()
        self._sampler = self.profile.sampler(seed)

    def now_ns(self) -> int:
        return self._clock.now_ns()

    def wait_until_ns(self, t_ns: int) -> None:
        if t_ns > self._clock.now_ns():
            self._clock.set_ns(t_ns)

    def run(self, role: Role, fn: Callable[[], T]) -> tuple[T, int, int]:
        if self._sampler is None:
            raise RuntimeError("EmulatedTiming.run before start")
        t0 = self._clock.now_ns()
        value = fn()
        dt_s = {
            "init": self._sampler.init_s,
            "track": self._sampler.track_s,
            "predictor": self._sampler.predictor_s,
        }[role]()
        self._clock.advance_ns(round(dt_s * NS))
        return value, t0, self._clock.now_ns()


class MeasuredTiming:
    """Real compute, timed with a clock made fresh for each sequence (frame 0 is shown at its epoch)."""

    def __init__(self, clock_factory: Callable[[], Clock], wait_timeout_s: float = 60.0) -> None:
        self._factory = clock_factory
        self._clock: Clock = clock_factory()
        self._timeout_s = wait_timeout_s

    def start(self, seed: list[int]) -> None:
        self._clock = self._factory()

    def now_ns(self) -> int:
        return self._clock.now_ns()

    def wait_until_ns(self, t_ns: int) -> None:
        if not self._clock.wait_until(t_ns / NS, timeout_s=self._timeout_s):
            raise TimeoutError(f"clock did not reach {t_ns / NS:.3f} s within {self._timeout_s} s")

    def run(self, role: Role, fn: Callable[[], T]) -> tuple[T, int, int]:
        t0 = self._clock.now_ns()
        value = fn()
        return value, t0, self._clock.now_ns()


@dataclass(frozen=True)
class RunConfig:
    fps: float = 30.0
    seed: int = 0
    #: most frames a predictor forecasts after one tracker output
    max_forecast_frames: int = 8

    def __post_init__(self) -> None:
        require_positive(self, "fps", where="run")
        at_least("max_forecast_frames", self.max_forecast_frames, 1)


def sequence_seed(seed: int, name: str) -> list[int]:
    """A per-sequence seed: the run seed plus a stable hash of the sequence name."""
    return [int(seed), zlib.crc32(name.encode())]


class OnlineRunner:
    """Runs one tracker (+ optional predictor) over sequences, producing :class:`RawSequence` s."""

    def __init__(
        self,
        tracker_factory: Callable[[Sequence, list[int]], Tracker],
        timing: Timing,
        predictor_factory: Callable[[float], Predictor] | None = None,
        config: RunConfig | None = None,
        name: str = "tracker",
    ) -> None:
        self.tracker_factory = tracker_factory
        self.predictor_factory = predictor_factory
        self.timing = timing
        self.config = config or RunConfig()
        self.name = name
        self.grid = FrameGrid(self.config.fps)

    # frame f is shown at ceil(f / fps) ns; the newest frame at t is floor(t * fps)
    def frame_time_ns(self, f: int) -> int:
        return self.grid.frame_time_ns(f)

    def newest_frame(self, t_ns: int) -> int:
        return self.grid.newest_frame(t_ns)

    def run_sequence(self, seq: Sequence) -> RawSequence:
        cfg = self.config
        seed = sequence_seed(cfg.seed, seq.name)
        tracker = self.tracker_factory(seq, seed)
        predictor = self.predictor_factory(cfg.fps) if self.predictor_factory else None
        tell = tracker.needs_frame_index
        n = seq.n_frames
        init_box = Box.from_xywh(seq.gt_xywh[0]).validated(f"sequence {seq.name!r}: ground truth of frame 0")

        def image(f: int) -> np.ndarray | None:
            return seq.frame(f) if seq.has_frames else None

        if not seq.has_frames and not tell:
            raise ValueError(
                f"sequence {seq.name!r} has no images; only an oracle tracker (gt-noise) can run on it"
            )
        self.timing.start(seed)
        results: list[TrackResult] = []
        preds: list[Prediction] = []
        frame0 = image(0)
        if tell:
            tracker.set_frame_index(0)
        _, t0, t1 = self.timing.run("init", lambda: tracker.init(frame0, init_box))
        res = TrackResult(0, init_box, 1.0, t0 / NS, t1 / NS)
        results.append(res)
        pred_dur_ns = 0
        if predictor is not None:  # reset() takes the init box of frame 0; updates start at frame 1
            predictor.reset(init_box, 0, seq.image_size_px)
        n_fallback = n_invalid = 0
        last = 0
        end_ns = self.grid.frame_time_ns(n)  # no frame is shown from here on
        while True:
            now = self.timing.now_ns()
            pick = pick_newest(self.grid.times_ns(last + 1, n), now, end=end_ns)
            if pick is None:
                break
            f = last + 1 + pick.index
            if pick.t_start > now:  # faster than the frame rate: wait for the next frame
                self.timing.wait_until_ns(pick.t_start)
            frame = image(f)
            if tell:
                tracker.set_frame_index(f)
            hint = predictor is not None and tracker.accepts_search_centre

            def step(frame=frame, f=f, hint=hint):
                # the 2021 PVT pre-forecaster: centre the search region where the target should be
                # (its cost is the tracker's: it runs before the tracker can start)
                if hint:
                    pre = predictor.pre_forecast(f)
                    if pre is not None and pre.is_finite():
                        tracker.set_search_centre(pre.cx_px, pre.cy_px)
                return tracker.track(frame)

            out, ts, td = self.timing.run("track", step)
            box, score, unclipped = out.box, float(out.score), out.unclipped_box
            if not box.is_finite() or box.w_px < 0 or box.h_px < 0 or not math.isfinite(score):
                # an unusable output (NaN, negative size): the previous box stands, counted in meta
                n_invalid += 1
                box, score, unclipped = results[-1].box, 0.0, None
            res = TrackResult(f, box, score, ts / NS, td / NS, unclipped)
            results.append(res)
            if predictor is not None:
                predictor.update(res, tracker.features() if predictor.requires_features else None)
                targets = self._targets(f, td - ts + pred_dur_ns, td + pred_dur_ns, n)
                if targets:
                    made, ps, pd = self.timing.run(
                        "predictor", lambda targets=targets: predictor.predict(targets)
                    )
                    pred_dur_ns = pd - ps
                    if len(made) != len(targets):
                        raise ValueError(
                            f"predictor returned {len(made)} forecasts for {len(targets)} target frames"
                        )
                    for p, t in zip(made, targets):
                        # a predictor that cannot bridge the gap returns the tracker box: not a forecast,
                        # the pairing falls back to the raw outputs there
                        if p.source == PredictionSource.TRACKER:
                            n_fallback += 1
                            continue
                        preds.append(dataclasses.replace(p, target_frame=float(t), t_made_s=pd / NS))
            last = f
        if n_invalid:
            log.warning(
                "%s on %s: %d tracker outputs were not finite boxes; the previous box stands",
                self.name,
                seq.name,
                n_invalid,
            )
        return RawSequence.from_results(
            seq.name,
            self.name,
            cfg.fps,
            results,
            preds,
            meta={
                "seed": cfg.seed,
                "n_frames": n,
                "n_predictor_fallbacks": n_fallback,
                "n_invalid_outputs": n_invalid,
            },
        )

    def _targets(self, f: int, step_ns: int, t_avail_ns: int, n: int) -> list[int]:
        """Frames worth forecasting (:func:`pvtpp.schedule.forecast_targets`): from the first whose
        σ=1 deadline is after the forecasts are ready, through the frame shown when the next output
        arrives if it takes as long as this step (:func:`pvtpp.schedule.forecast_horizon`)."""
        return forecast_targets(
            f,
            self.newest_frame(t_avail_ns),
            step_ns * self.config.fps / NS,
            max_frames=self.config.max_forecast_frames,
            last_frame=n - 1,
        )


def run_dataset(
    runner: OnlineRunner,
    dataset: Dataset,
    out_dir: str | Path | None = None,
    raw_format: Literal["jsonl", "pkl"] = "jsonl",
    progress: bool = True,
) -> dict[str, RawSequence]:
    """Run every sequence; write ``out_dir/<video>.jsonl`` (or ``.pkl``) when ``out_dir`` is given."""
    from tqdm import tqdm

    out: dict[str, RawSequence] = {}
    for seq in tqdm(
        dataset.sequences, desc=f"run {runner.name}", unit="seq", disable=not progress, leave=False
    ):
        raw = runner.run_sequence(seq)
        out[seq.name] = raw
        if out_dir is not None:
            d = Path(out_dir)
            if raw_format == "jsonl":
                write_raw_jsonl(raw, d / f"{seq.name}.jsonl")
            else:
                write_official_pickle(raw, d / f"{seq.name}.pkl")
    return out


def tracker_factory_for(
    tracker_id: str, tracker_config: Any = None, checkpoint: str | Path | None = None
) -> Callable[[Sequence, list[int]], Tracker]:
    """A factory for a registered tracker.

    ``gt-noise`` (``needs_ground_truth``) is built per sequence with the sequence's ground truth and
    a per-sequence seed (``config.seed`` mixed with the sequence-name hash). Other trackers are
    built once (``checkpoint=`` passed when given) and re-``init``-ed for every sequence.
    """
    from pvtpp.registries import TRACKERS
    from pvtpp.trackers import tracker_class

    factory = TRACKERS.load(tracker_id)
    # registry entries are classes or factory functions; a tracker that needs the ground truth
    # registers its class (see Tracker.needs_ground_truth)
    gt_class = tracker_class(tracker_id)
    shared: list[Tracker] = []

    def make(seq: Sequence, seed: list[int]) -> Tracker:
        if gt_class is not None and gt_class.needs_ground_truth:
            cfg = tracker_config
            if cfg is not None and hasattr(cfg, "seed"):
                cfg = dataclasses.replace(cfg, seed=(int(cfg.seed) * 1_000_003 + seed[1]) % (2**31))
            elif cfg is None:
                from pvtpp.trackers.gt_noise import GtNoiseConfig

                cfg = GtNoiseConfig(seed=seed[1] % (2**31))
            return gt_class(seq.gt_xywh, cfg)
        if not shared:
            kwargs: dict[str, Any] = {} if checkpoint is None else {"checkpoint": checkpoint}
            shared.append(
                factory(tracker_config, **kwargs) if tracker_config is not None else factory(**kwargs)
            )
        return shared[0]

    return make


def predictor_factory_for(predictor_id: str | None) -> Callable[[float], Predictor] | None:
    """A factory for a registered predictor, or None for ``none``."""
    if predictor_id in (None, "", "none"):
        return None
    from pvtpp.registries import PREDICTORS

    cls = PREDICTORS.load(predictor_id)
    return lambda fps: cls(fps=fps)
