"""What a run leaves behind: ``summary.json`` (the metrics of what was flown, with the mission and
its outcome), the plots, the annotated video, and ``run.json`` (the provenance: ports, processes,
phases, acknowledgements, status texts)."""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from missions.flight import FlightState
from missions.launch import FLIGHT_LOG, GROUND_TRUTH, RAW_VIDEO, SUMMARY, RunnerPorts
from missions.spec import MissionSpec
from pvtpp.records.flightlog import FlightRecord

__all__ = [
    "TRACKING_NEVER_STARTED",
    "MissionResult",
    "summarize_run",
    "tracking_failure",
    "wait_for_plots",
    "write_run_info",
]

log = logging.getLogger(__name__)

#: the plot threads of :func:`summarize_run` (``background_plots``) not yet waited for
_PLOTTERS: list[threading.Thread] = []
#: one figure at a time in this process (pyplot's state is shared by its threads)
_PLOT_LOCK = threading.Lock()

#: ``failure.kind`` of a mission whose tracker never gave a valid box while following
TRACKING_NEVER_STARTED = "tracking-never-started"


@dataclass
class MissionResult:
    out_dir: Path
    summary: dict[str, Any]
    exit_code: int

    @property
    def failure(self) -> dict[str, Any] | None:
        return self.summary.get("failure")


def tracking_failure(
    records: Sequence[FlightRecord], eval_frames: tuple[int, int] | None
) -> dict[str, Any] | None:
    """The failure of a mission that followed (``eval_frames`` known) but whose tracker never gave
    a valid box for a frame of the follow phase; None when it did, or when nothing was followed.

    ``reasons`` counts why the follow phase's results were invalid (the records' ``reason``)."""
    if eval_frames is None:
        return None
    lo, hi = eval_frames
    window = [r for r in records if lo <= r.frame_index <= hi]
    if any(r.valid for r in window):
        return None
    reasons: dict[str, int] = {}
    for r in window:
        reasons[r.reason or "invalid"] = reasons.get(r.reason or "invalid", 0) + 1
    return {
        "kind": TRACKING_NEVER_STARTED,
        "message": "tracking never started: no valid tracker box in the follow phase "
        f"({len(window)} results, frames {lo}-{hi})",
        "phase": "follow",
        "reasons": dict(sorted(reasons.items())),
    }


def summarize_run(
    spec: MissionSpec,
    out_dir: Path,
    state: FlightState,
    failure: dict[str, Any] | None,
    lost_min_frames: int = 5,
    video_frames: Sequence[int] | None = None,
    provenance: dict[str, Any] | None = None,
    background_plots: bool = False,
) -> dict[str, Any]:
    """Read the run's files back, compute the metrics, write summary.json and the plots.

    With ``background_plots`` the plots are drawn in a thread after this returns (summary.json is
    written already): :func:`wait_for_plots` waits for them, and so does this process's exit
    (a non-daemon thread; a worker process of a pool joins it before it ends).

    ``provenance`` (:func:`missions.provenance.run_provenance`): its ``checkpoints`` (names, paths,
    sha256) go into the summary, so runs with different weights are told apart there."""
    from missions.records import read_flight, read_truth
    from missions.report import compute_summary, plot_cle, plot_trajectories, write_json

    problems: list[str] = []
    truth_path = out_dir / GROUND_TRUTH
    log_path = out_dir / FLIGHT_LOG
    truth = read_truth(truth_path, problems) if truth_path.exists() else []
    if log_path.exists():
        records, forecasts = read_flight(log_path, problems)
    else:
        records, forecasts = [], []
        problems.append(f"{log_path}: no flight log was written")
    eval_frames = None
    if state.acquisition_frame is not None:
        end_t = state.follow_end_t_s if state.follow_end_t_s is not None else math.inf
        last = [t.frame_index for t in truth if t.frame_index >= state.acquisition_frame and t.t_s <= end_t]
        if last:
            eval_frames = (state.acquisition_frame, max(last))
    if failure is None:
        failure = tracking_failure(records, eval_frames)
    # paths inside the run directory are given relative to it, so summaries of two runs compare equal
    problems = [p.replace(f"{out_dir}/", "") for p in problems]
    meta = {
        "mission": spec.name,
        "scenario": spec.scenario,
        "seed": spec.seed,
        "clock": spec.clock,
        "duration_s": spec.duration_s,
        "tracker": spec.tracker.name,
        "predictor": spec.predictor.name,
        "latency": spec.latency_spec.label,
        "acquisition": None
        if state.acquisition_box is None
        else {"frame_index": state.acquisition_frame, "box_xywh": list(state.acquisition_box.to_xywh())},
        "landed": state.landed,
        "landing_note": state.landing_note,
        "failure": failure,
        # > 0: a camera command went out without the lockstep sync, the run may not repeat exactly
        "lockstep_sync_fallbacks": state.sync_fallbacks,
        "problems": problems,
    }
    if provenance is not None:
        meta["checkpoints"] = provenance["checkpoints"]
    summary, pairs = compute_summary(
        truth,
        records,
        init_box=state.acquisition_box,
        eval_frames=eval_frames,
        standoff_m=spec.control.standoff_m,
        lost_min_frames=lost_min_frames,
        meta=meta,
        forecasts=forecasts,
    )
    summary["wrong_object"] = None
    if eval_frames is not None:
        from missions.recovery import tracked_wrong_object, wrong_object_entry

        lo, hi = eval_frames
        window = [t for t in truth if lo <= t.frame_index <= hi]
        summary["wrong_object"] = wrong_object_entry(tracked_wrong_object(window, records))
    write_json(out_dir / SUMMARY, summary)
    title = f"{spec.name}: {spec.predictor.name} @ {spec.latency_spec.label}"

    def plots() -> None:
        with _PLOT_LOCK:
            if pairs:
                plot_cle(pairs, out_dir / "cle.png", title)
            if truth:
                plot_trajectories(truth, out_dir / "trajectory.png", title, frames=eval_frames)

    if background_plots:
        th = threading.Thread(target=_logged(plots, out_dir), name=f"plots-{out_dir.name}")
        _PLOTTERS.append(th)
        th.start()
    else:
        plots()
    raw = out_dir / RAW_VIDEO
    if video_frames and raw.exists():
        from missions.report import annotate_video

        annotate_video(raw, video_frames, pairs, out_dir / "annotated.mp4")
        raw.unlink()
    return summary


def _logged(fn: Any, out_dir: Path) -> Any:
    def run() -> None:
        try:
            fn()
        except Exception:  # a thread's error would go to stderr only: log it with the run's name
            log.exception("%s: drawing the plots failed", out_dir)

    return run


def wait_for_plots(timeout_s: float | None = None) -> bool:
    """Wait for the plots that :func:`summarize_run` draws in the background in this process;
    True when all are drawn."""
    while _PLOTTERS:
        th = _PLOTTERS[0]
        th.join(timeout_s)
        if th.is_alive():
            return False
        _PLOTTERS.remove(th)
    return True


def write_run_info(
    out_dir: Path,
    ports: RunnerPorts,
    stops: Sequence[Any],
    state: FlightState,
    gcs: Any,
    recorder: Any,
    exit_code: int,
    provenance: dict[str, Any] | None = None,
) -> None:
    """``run.json``: how the run went (``gcs`` and ``recorder`` are None when they never opened) and
    what it was made of (``provenance``: :func:`missions.provenance.run_provenance`)."""
    from missions.report import write_json

    run_info = {
        "ports": dataclasses.asdict(ports),
        "processes": [dataclasses.asdict(s) for s in stops],
        "phases": [{"phase": p.value, "sim_t_s": t} for p, t in state.phase_times],
        "camera_status_counts": {} if gcs is None else gcs.state.camera_status_counts,
        "acks": [] if gcs is None else [dataclasses.asdict(a) for a in gcs.state.acks],
        "statustexts": [] if gcs is None else gcs.state.statustexts,
        "recorder_errors": [] if recorder is None else recorder.errors,
        "exit_code": exit_code,
        "provenance": provenance,
    }
    write_json(out_dir / "run.json", run_info)
