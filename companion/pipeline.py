"""The latency-aware tracking loop: newest frame when the tracker is free, stale frames dropped.

:class:`TrackingPipeline` is stepped by its owner once per control tick (``step(now_s)``). It
keeps the frames that arrived and, whenever the tracker is free, starts it on the **newest** frame
captured by then (:func:`pvtpp.schedule.pick_newest`, the rule the bench runner uses too); every older frame that was never processed is dropped and counted
(``stats.dropped_stale``). Each result records the frame's capture time and the times the tracker
started and finished.

Two timing modes, one code path:

* **measured** (``latency=None``): the tracker runs in a worker thread; start and done times are
  read from the clock (a :class:`~pvtpp.clock.MonotonicClock` in a real flight).
* **emulated** (a :class:`LatencyModel`): the tracker computes at once, but its result becomes
  *available* only at ``t_start + latency (+ predictor cost)``, with the latency drawn from the
  model. The tracker becomes free at that instant and takes the newest frame captured by then.
  On a :class:`~pvtpp.clock.VirtualClock` in lockstep this reproduces an onboard computer's timing
  bit for bit.

Times: the pipeline works in the companion's clock seconds. The predictor works in world time
(frame ``f`` at ``f / fps``): the offset between the two is fixed when tracking starts, and the
pipeline converts both ways (:meth:`predict_at` takes clock seconds).
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import math
from collections.abc import Callable

from companion.appearance import APPEARANCE_REASON, AppearanceWatch
from companion.egomotion import CameraPose, EgoMotion
from companion.latency import FixedLatency, LatencyModel, ProfileLatency, resolve_latency
from companion.observation import Observation, PipelineStats, unusable
from companion.reacquire import Reacquirer, redetect_into, resume_tracker
from companion.sources.base import Frame
from companion.tracker_jobs import DeferredRun, TrackerJob, TrackerWorker
from pvtpp.clock import Clock
from pvtpp.predictors.base import Predictor
from pvtpp.schedule import pick_newest
from pvtpp.trackers.base import Tracker, TrackerFeatures
from pvtpp.types import Box, Prediction, PredictionSource, TrackerOutput, TrackResult

log = logging.getLogger(__name__)

#: where a tracker that can move its search region (Siamese) is told to search each frame:
#: "pre-forecast" where the predictor's pre-forecaster says (pvt-dual-kf, as the 2021 PVT does; the
#: others give none), "forecast" also the post-forecast of any predictor for that frame (beyond the
#: paper's PVT++, which only post-forecasts), "off" never (around the last box, as pysot does)
SEARCH_HINTS = ("pre-forecast", "forecast", "off")

__all__ = [
    "FixedLatency",
    "LatencyModel",
    "Observation",
    "PipelineStats",
    "ProfileLatency",
    "TrackingPipeline",
    "resolve_latency",
]


class TrackingPipeline:
    def __init__(
        self,
        tracker: Tracker,
        predictor: Predictor,
        clock: Clock,
        *,
        latency: LatencyModel | None = None,
        predictor_latency_s: float = 0.0,
        emulate_predictor_cost: bool = True,
        ego_motion: bool = False,
        search_hint: str = "pre-forecast",
        min_score: float = 0.0,
        max_buffer: int = 64,
    ) -> None:
        self.tracker = tracker
        self.predictor = predictor
        self.clock = clock
        self.latency = latency
        self.predictor_latency_s = float(predictor_latency_s)
        self.emulate_predictor_cost = emulate_predictor_cost
        self.ego_motion = ego_motion
        if search_hint not in SEARCH_HINTS:
            raise ValueError(f"search_hint must be one of {SEARCH_HINTS}, got {search_hint!r}")
        self.search_hint = search_hint
        self._ego: EgoMotion | None = None
        self._pose_now: CameraPose | None = None
        #: the owner's attitude at a frame's exposure, asked when the frame's box is used (None:
        #: the frame's header): a header built from telemetry at arrival is refined once the
        #: telemetry after the exposure is in (companion.attitude)
        self.pose_source: Callable[[Frame], CameraPose | None] | None = None
        self.min_score = float(min_score)
        self.stats = PipelineStats()
        self._buffer: collections.deque[Frame] = collections.deque(maxlen=max_buffer)
        self._last_seen: int | None = None
        self._last_started: int | None = None
        self._job: TrackerJob | None = None
        self._free_at_s: float | None = None
        self._offset_s = 0.0  # clock seconds minus world seconds
        self._image_hw: tuple[int, int] | None = None
        self.active = False
        self.last_valid: Observation | None = None
        self._anchor_stable: Box | None = None  # last_valid's box in the predictor's coordinates
        #: the re-acquisition rule after LOST (companion.reacquire; None: the owner stops at LOST)
        self.reacquire: Reacquirer | None = None
        #: the colour check of the tracked boxes (companion.appearance; None: off)
        self.appearance: AppearanceWatch | None = None
        self._worker = TrackerWorker()
        #: emulated timing: compute a job when :meth:`run_deferred` is called or its result is
        #: needed, not when it starts (companion.tracker_jobs; lockstep sets it)
        self.defer_emulated = False

    # ----- frames ----------------------------------------------------------------------------------
    def feed(self, frames: list[Frame]) -> None:
        for f in frames:
            if f.header is not None:
                pose = CameraPose.from_header(f.header)
                if pose is not None:
                    self._pose_now = pose
            self.stats.frames_in += 1
            self._last_seen = f.frame_index
            if self.active and len(self._buffer) == self._buffer.maxlen:
                self.stats.dropped_stale += 1
            self._buffer.append(f)

    @property
    def in_flight(self) -> int:
        """1 while the tracker works on a frame whose result is not yet available."""
        return 1 if self._job is not None else 0

    @property
    def waiting(self) -> int:
        """Frames that arrived and are neither processed nor dropped yet."""
        return len(self._buffer)

    @property
    def stabilised(self) -> bool:
        """True while forecasts come from ego-motion-compensated boxes: their motion is the
        target's own angular motion, not its motion in the (turning) camera's image."""
        return self._ego is not None

    @property
    def newest_frame(self) -> Frame | None:
        return self._buffer[-1] if self._buffer else None

    # ----- start / stop ----------------------------------------------------------------------------
    def start(self, frame: Frame, box: Box) -> None:
        """(Re)start tracking ``box`` in ``frame`` (normally the newest frame)."""
        box = box.validated("initial box")
        self._abandon_job()
        if self.tracker.needs_frame_index:  # the gt-noise oracle reads that frame's ground truth
            self.tracker.set_frame_index(frame.frame_index)
        self.tracker.init(frame.image, box)
        self._image_hw = (frame.height_px, frame.width_px)
        if self.reacquire is not None:
            self.reacquire.end()
            self.reacquire.note_template(frame.image, box)
        if self.appearance is not None:
            self.appearance.start(frame.image, box)
        self._reset_prediction(frame, box)
        self._offset_s = frame.t_capture_s - frame.frame_index / self.predictor.fps
        self._last_started = frame.frame_index
        self._free_at_s = frame.t_capture_s
        # frames up to the init frame are consumed by the init
        while self._buffer and self._buffer[0].frame_index <= frame.frame_index:
            self._buffer.popleft()
        self.active = True
        self.last_valid = Observation(
            frame.frame_index,
            frame.t_capture_s,
            frame.t_capture_s,
            frame.t_capture_s,
            TrackerOutput(box, 1.0),
            True,
            "init",
        )
        log.info("tracking started on frame %d with box %s", frame.frame_index, box.to_xywh())

    def _reset_prediction(self, frame: Frame, box: Box) -> None:
        """The predictor starts afresh on ``box`` in ``frame`` (a new ego-motion reference)."""
        self._ego = None
        if self.ego_motion and frame.header is not None:
            try:
                self._ego = EgoMotion(frame.header)
                self._pose_now = CameraPose.from_header(frame.header)
            except ValueError as exc:
                log.warning("ego-motion compensation off for this track: %s", exc)
        self._anchor_stable = self._stable(box, frame)
        if self._ego is not None:
            # stabilised coordinates may leave the image: no image size, so nothing clips them
            self.predictor.reset(self._anchor_stable, frame.frame_index, None)
        else:
            self.predictor.reset(box, frame.frame_index, (frame.width_px, frame.height_px))

    def stop(self) -> None:
        self._abandon_job()
        self.active = False
        if self.reacquire is not None:
            self.reacquire.end()

    # ----- re-acquisition after LOST (companion.reacquire) ----------------------------------------------
    @property
    def searching(self) -> bool:
        """True while the tracker re-detects around the last accepted box (no forecasts)."""
        return self.reacquire is not None and self.reacquire.searching

    def begin_search(self, now_s: float) -> bool:
        """The target was lost: search for it from the next frame on (False: this pipeline has no
        re-acquisition, the owner stops it)."""
        last = self.last_valid
        if self.reacquire is None or not self.active or last is None or last.box is None:
            return False
        self._abandon_job()
        self.reacquire.begin(last.box, now_s)
        log.info("target lost at t=%.3f: re-detecting around %s", now_s, last.box.to_xywh())
        return True

    def _search_around(self, frame: Frame) -> tuple[Box, float]:
        """Where to re-detect in ``frame``: the last accepted box, redrawn for the frame's camera
        attitude when the track is stabilised (or the predicted box, :meth:`Reacquirer.around`),
        and how wide (:meth:`Reacquirer.widen`)."""
        assert self.reacquire is not None and self.last_valid is not None and self.last_valid.box is not None
        box = self.last_valid.box
        if self._ego is not None and self._anchor_stable is not None:
            drawn = self._ego.to_image(self._anchor_stable, self._pose_of(frame))
            box = drawn if drawn.is_finite() and drawn.is_valid() else box
        return self.reacquire.around(frame, box), self.reacquire.widen(frame.t_capture_s)

    def _judge_search(self, job: TrackerJob) -> Observation:
        f, reacq = job.frame, self.reacquire
        assert job.search is not None and reacq is not None and job.t_done_s is not None
        d = reacq.judge(f.frame_index, f.t_capture_s, job.candidates, *job.search)
        out = (
            TrackerOutput(d.candidate, float(d.score))
            if d.candidate is not None and d.score is not None
            else None
        )
        reason = d.reason
        obs = Observation(
            f.frame_index,
            f.t_capture_s,
            job.t_start_s,
            job.t_done_s,
            out,
            d.accepted,
            reason,
            job.predictor_latency_s,
        )
        if not d.accepted or d.candidate is None:
            self.stats.invalid[reason] = self.stats.invalid.get(reason, 0) + 1
            return obs
        reacq.end()
        if self.appearance is not None:
            self.appearance.resume()
        try:  # the track goes on from the candidate, with its template; the predictor starts afresh
            resume_tracker(self.tracker, f, d.candidate)
            self._reset_prediction(f, d.candidate)
        except Exception as exc:  # the hold goes on: the owner sees no re-acquisition
            log.warning("re-acquisition on frame %d failed: %s", f.frame_index, exc)
            self.stop()
            return dataclasses.replace(obs, valid=False, reason="reacquire_failed")
        self.last_valid = obs
        log.info("target re-acquired on frame %d at %s (%s)", f.frame_index, d.candidate.to_xywh(), d.why)
        return obs

    def run_deferred(self) -> None:
        """Compute the started job if it was deferred (:attr:`defer_emulated`) and has not run."""
        if self._job is not None and isinstance(self._job.future, DeferredRun):
            self._job.future.run()

    def _abandon_job(self) -> None:
        if self._job is not None:
            self._worker.abandon(self._job)
        self._job = None

    def close(self) -> None:
        self.stop()
        self._worker.close()

    # ----- time mapping ------------------------------------------------------------------------------
    def world_s(self, t_clock_s: float) -> float:
        return t_clock_s - self._offset_s

    def frame_at(self, t_clock_s: float) -> float:
        """The (fractional) frame index shown at clock time ``t_clock_s``."""
        return self.world_s(t_clock_s) * self.predictor.fps

    # ----- the loop ----------------------------------------------------------------------------------
    def step(self, now_s: float) -> list[Observation]:
        """Deliver the results available by ``now_s`` and start the tracker on the newest frame."""
        out: list[Observation] = []
        if not self.active:
            return out
        for _ in range(10_000):  # bounded: each pass delivers a result or starts a job
            if self._job is not None:
                obs = self._collect(now_s)
                if obs is None:
                    break
                out.append(obs)
                if not self.active:
                    break
                continue
            if not self._start_next(now_s):
                break
        return out

    def _start_next(self, now_s: float) -> bool:
        assert self._free_at_s is not None
        pending = [
            f for f in self._buffer if self._last_started is None or f.frame_index > self._last_started
        ]
        # measured: the tracker is free now (it starts now); emulated: since its last result
        free_at = now_s if self.latency is None else self._free_at_s
        pick = pick_newest([f.t_capture_s for f in pending], free_at, now=now_s, tolerance=1e-12)
        if pick is None:
            return False
        t_start = pick.t_start
        frame = pending[pick.index]
        self.stats.dropped_stale += pick.skipped
        while self._buffer and self._buffer[0].frame_index <= frame.frame_index:
            self._buffer.popleft()
        self._last_started = frame.frame_index
        search = self._search_around(frame) if self.searching else None
        cands: list[TrackerOutput] = []
        if search is not None:
            job_args = (self.tracker, frame, *search, cands, self.clock, self.reacquire)
            run: Callable[[], tuple] = lambda: redetect_into(*job_args)  # noqa: E731
        else:
            hint = self._search_hint(frame)  # here, not in the worker: the predictor is not thread-safe
            run = lambda: self._run_tracker(frame, hint)  # noqa: E731
        if self.latency is None:
            job = TrackerJob(frame, self.clock.now_s(), None, self._worker.submit(run))
        else:  # computed now, available at t_start + latency
            future = self._worker.defer(run) if self.defer_emulated else self._worker.run_now(run)
            lat = float(self.latency.sample_s(frame.frame_index))
            if not (math.isfinite(lat) and lat >= 0):
                raise ValueError(f"latency model gave {lat!r} s for frame {frame.frame_index}")
            pred_lat = self.predictor_latency_s
            sample_pred = getattr(self.latency, "predictor_sample_s", None)
            if self.emulate_predictor_cost and sample_pred is not None:
                pred_lat += float(sample_pred())
            job = TrackerJob(frame, t_start, t_start + lat + pred_lat, future)
            job.predictor_latency_s = pred_lat
        job.search, job.candidates = search, cands
        self._job = job
        return True

    def _search_hint(self, frame: Frame) -> tuple[float, float] | None:
        """Where to centre the tracker's search on ``frame``, in that frame's pixels: the predictor's
        pre-forecast (2021 PVT) or, with ``search_hint="forecast"``, its forecast; None when the
        tracker or the predictor has no use for one, or when the centre lies outside the frame (a
        forecast gone wild, e.g. drawn behind the camera: the tracker keeps its own centre;
        counted in ``stats.hints_off_frame``)."""
        if self.search_hint == "off" or not self.tracker.accepts_search_centre:
            return None
        try:
            pre = self.predictor.pre_forecast(frame.frame_index)
            if pre is None and self.search_hint == "forecast":
                p = self.predictor.predict([float(frame.frame_index)])[0]
                # a forecast only: not the tracker's own box, nor the init box before the first
                # result (the tracker's init centre is pysot's x + (w - 1) / 2, the box's x + w / 2)
                pre = p.box if p.source == PredictionSource.PREDICTOR else None
        except Exception as exc:  # a hint is optional: the tracker searches around its last box
            log.warning("search hint failed for frame %d: %s", frame.frame_index, exc)
            return None
        if pre is None or not pre.is_finite():
            return None
        if self._ego is not None:
            pre = self._ego.to_image(pre, self._pose_of(frame))
        cx, cy = pre.cx_px, pre.cy_px
        if not (math.isfinite(cx) and math.isfinite(cy)):
            return None
        h, w = frame.image.shape[:2]
        if not (0.0 <= cx <= w and 0.0 <= cy <= h):
            self.stats.hints_off_frame += 1
            return None
        self.stats.hints_used += 1
        return cx, cy

    def _run_tracker(
        self, frame: Frame, hint: tuple[float, float] | None = None
    ) -> tuple[TrackerOutput | None, TrackerFeatures | None, str, float]:
        try:
            if hint is not None:
                self.tracker.set_search_centre(*hint)
            if self.tracker.needs_frame_index:
                self.tracker.set_frame_index(frame.frame_index)
            output = self.tracker.track(frame.image)
            features = self.tracker.features() if self.predictor.requires_features else None
            return output, features, "", self.clock.now_s()
        except Exception as exc:  # a tracker failure must not stop the loop; it is reported
            log.warning("tracker failed on frame %d: %s: %s", frame.frame_index, type(exc).__name__, exc)
            return None, None, f"tracker_error: {type(exc).__name__}", self.clock.now_s()

    def _collect(self, now_s: float) -> Observation | None:
        job = self._job
        assert job is not None
        if job.t_done_s is None:  # measured: done when the worker is
            if not job.future.done():
                return None
            job.t_done_s = max(job.take(), job.t_start_s)
        elif job.t_done_s > now_s:  # emulated: not due yet
            return None
        else:
            job.take()
        self._job = None
        self._free_at_s = job.t_done_s
        self.stats.processed += 1
        if job.search is not None:
            return self._judge_search(job)
        obs = self._judge(job)
        if obs.valid:
            self.last_valid = obs
            self._anchor_stable = self._stable(obs.output.box, job.frame)  # type: ignore[union-attr]
            try:
                self.predictor.update(
                    TrackResult(
                        obs.frame_index,
                        self._anchor_stable,
                        float(obs.output.score),  # type: ignore[union-attr]
                        self.world_s(obs.t_start_s),
                        self.world_s(obs.t_done_s),
                        self._stable_or_none(obs.output.unclipped_box, job.frame),  # type: ignore[union-attr]
                    ),
                    job.features,
                )
            except Exception as exc:  # a predictor failure is reported, tracking goes on
                log.warning("predictor update failed on frame %d: %s", obs.frame_index, exc)
                self.stats.prediction_failures += 1
        else:
            self.stats.invalid[obs.reason] = self.stats.invalid.get(obs.reason, 0) + 1
        return obs

    def _judge(self, job: TrackerJob) -> Observation:
        f = job.frame
        assert job.t_done_s is not None

        reason = unusable(job.output, job.error, self.min_score, self._image_hw)
        watch = self.appearance
        if (
            not reason
            and watch is not None
            and job.output is not None
            and watch.check(f.image, job.output.box)
        ):
            reason = APPEARANCE_REASON
        return Observation(
            f.frame_index,
            f.t_capture_s,
            job.t_start_s,
            job.t_done_s,
            job.output,
            not reason,
            reason,
            job.predictor_latency_s,
        )

    # ----- prediction ----------------------------------------------------------------------------------
    def _pose_of(self, frame: Frame) -> CameraPose:
        """The camera attitude at ``frame``'s exposure (:attr:`pose_source`'s, else its header's,
        else the newest known one)."""
        assert self._ego is not None
        pose = self.pose_source(frame) if self.pose_source is not None else None
        if pose is None and frame.header is not None:
            pose = CameraPose.from_header(frame.header)
        return pose or self._pose_now or self._ego.ref

    def _stable_or_none(self, box: Box | None, frame: Frame) -> Box | None:
        return None if box is None else self._stable(box, frame)

    def _stable(self, box: Box, frame: Frame) -> Box:
        if self._ego is None:
            return box
        return self._ego.to_stable(box, self._pose_of(frame))

    def predict_frames(self, target_frames: list[float]) -> list[Prediction] | None:
        """Forecasts in image pixels for the camera attitude of the newest frame; None on failure
        (and while re-detecting: no forecast across the gap)."""
        if not self.active or self.searching:
            return None
        try:
            preds = self.predictor.predict(target_frames)
        except Exception as exc:  # reported and counted; the controller sends nothing this tick
            log.warning("predictor failed: %s: %s", type(exc).__name__, exc)
            self.stats.prediction_failures += 1
            return None
        if self._ego is not None:
            pose = self._pose_now or self._ego.ref
            out = []
            for p in preds:
                box = self._ego.to_image(p.box, pose) if p.box.is_finite() else p.box
                out.append(dataclasses.replace(p, box=box))
            preds = out
        return preds

    def predict_at(self, t_clock_s: float) -> Prediction | None:
        """The predictor's box at clock time ``t_clock_s``; None if not tracking or not finite."""
        preds = self.predict_frames([self.frame_at(t_clock_s)])
        if preds is None:
            return None
        p = preds[0]
        if not p.box.is_finite():
            self.stats.prediction_failures += 1
            return None
        return p
