"""The benchmark's end-to-end jobs, shared by the CLI and the demo: run to a folder, evaluate folders."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from pvtpp.bench.evaluate import EvalError, _official_names, evaluate_raw, load_raw_dir
from pvtpp.bench.pairing import pair_changes, parse_sigmas
from pvtpp.bench.report import build_report, write_csv, write_json
from pvtpp.bench.runner import (
    EmulatedTiming,
    MeasuredTiming,
    OnlineRunner,
    RunConfig,
    Timing,
    predictor_factory_for,
    run_dataset,
    tracker_factory_for,
)
from pvtpp.data.base import Dataset
from pvtpp.predictors.base import Predictor
from pvtpp.records.raw import RawSequence

__all__ = [
    "GT_FOLDER",
    "ScoringInputs",
    "demo",
    "evaluate_dirs",
    "export_official_pairs",
    "open_any_dataset",
    "predictor_factory",
    "predictor_label",
    "run_to_dir",
    "write_gt_folder",
]

log = logging.getLogger(__name__)


def open_any_dataset(
    spec: str,
    dataset_format: str | None = None,
    synthetic_sequences: int = 8,
    synthetic_frames: int = 300,
    seed: int = 0,
) -> Dataset:
    """``synthetic`` (seeded), or a dataset root on disk."""
    if spec in ("synthetic", "synthetic-v1"):
        from pvtpp.data.synthetic import make_synthetic

        return make_synthetic(n_sequences=synthetic_sequences, n_frames=synthetic_frames, seed=seed)
    from pvtpp.data.formats import open_dataset

    return open_dataset(spec, dataset_format)


@dataclass(frozen=True)
class ScoringInputs:
    """What a benchmark pairing reads, for :func:`evaluate_dirs` and :func:`export_official_pairs`:
    the dataset at ``gt`` (``dataset_format``: detected when None), every tracker's raw results
    under ``raw`` (at ``fps``), and the σ list (``start:stop:step``, a comma list, or values)."""

    gt: str | Path
    raw: str | Path
    fps: float = 30.0
    sigmas: str | np.ndarray = "0:1:0.02"
    dataset_format: str | None = None

    def load(self) -> tuple[np.ndarray, Dataset, dict[str, dict[str, RawSequence]]]:
        """The σ values, the dataset and the raw results (tracker -> video -> sequence)."""
        from pvtpp.data.formats import open_dataset

        s = self.sigmas
        sig = parse_sigmas(s) if isinstance(s, str) else np.asarray(s, dtype=np.float64)
        return sig, open_dataset(self.gt, self.dataset_format), load_raw_dir(self.raw, fps=self.fps)


def evaluate_dirs(
    inputs: ScoringInputs,
    out: str | Path,
    plot: str | Path | None = None,
    csv_path: str | Path | None = None,
    strict_precision: bool = False,
) -> dict[str, Any]:
    """Score every tracker under ``inputs.raw`` against the dataset at ``inputs.gt``; write JSON,
    CSV (and plot)."""
    from tqdm import tqdm

    sig, dataset, raws = inputs.load()
    fps = inputs.fps
    scores = [
        evaluate_raw(dataset, name, videos, sig, fps, strict_precision)
        for name, videos in tqdm(sorted(raws.items()), desc="eval", unit="tracker", leave=False)
    ]
    for s in scores:
        for w in s.warnings:
            log.warning("%s", w)
    report = build_report(scores, fps, dataset.name, strict_precision)
    write_json(report, out)
    write_csv(report, csv_path or Path(out).with_suffix(".csv"))
    if plot:
        from pvtpp.bench.plots import plot_elae

        plot_elae(report, plot)
    return report


def export_official_pairs(inputs: ScoringInputs, out: str | Path) -> int:
    """Write the pairing in the official ``rt_eva_new.py`` layout, ``out/<tracker>/<σ>/<video>.txt``
    (σ as ``str(round(σ, 2))``, one ``x,y,w,h`` row per ground-truth frame), so that the official
    e-LAE toolkit can score exactly the pairing used here. Returns the number of files written."""
    sig, dataset, raws = inputs.load()
    n = 0
    for tracker, videos in sorted(raws.items()):
        videos = _official_names(dataset, tracker, videos)  # UAVDT's <video>_gt.pkl, as bench eval
        names = set(dataset.names())
        missing = sorted(names - set(videos))
        if missing:
            raise EvalError(f"tracker {tracker!r}: no raw results for {', '.join(missing[:10])}")
        for seq in dataset:
            boxes = pair_changes(videos[seq.name], seq.n_frames, sig, inputs.fps).chosen_boxes()
            for k, s in enumerate(sig):
                path = Path(out) / tracker / str(round(float(s), 2)) / f"{seq.name}.txt"
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text("".join(",".join(repr(float(v)) for v in row) + "\n" for row in boxes[k]))
                n += 1
    return n


def _timing(latency: str) -> tuple[Timing, str]:
    if latency == "measured":
        from pvtpp.clock import MonotonicClock

        return MeasuredTiming(MonotonicClock), "measured"
    from pvtpp.bench.latency import resolve_profile

    prof = resolve_profile(latency)
    return EmulatedTiming(prof), prof.id or latency


def predictor_label(predictor: str, checkpoint: str | Path | None = None) -> str:
    """The predictor's part of a result-folder name: its id, a checkpoint file's stem, or
    ``<id>-<checkpoint stem>``."""
    if checkpoint is not None:
        return f"{predictor}-{Path(checkpoint).stem}"
    return Path(predictor).stem if _is_checkpoint_file(predictor) else predictor


def _is_checkpoint_file(predictor: str) -> bool:
    return predictor not in ("", "none") and Path(predictor).is_file()


def predictor_factory(
    predictor: str, checkpoint: str | Path | None = None
) -> Callable[[float], Predictor] | None:
    """A per-sequence predictor factory for ``predictor`` (a registry id, ``none``, or a checkpoint
    file) with optional weights, built through :func:`pvtpp.load_predictor` (the loader the
    companion uses for ``tracking.predictor`` / ``tracking.predictor_checkpoint``). The predictor
    is built once here, so a bad id or checkpoint fails before any sequence runs."""
    if checkpoint is None and not _is_checkpoint_file(predictor):
        return predictor_factory_for(predictor)
    if predictor in ("", "none"):
        raise ValueError("--predictor-checkpoint needs a predictor id (--predictor pvtpp-m, ...), not none")
    if checkpoint is not None and _is_checkpoint_file(predictor):
        raise ValueError(
            f"predictor {predictor!r} is a checkpoint file already; give either --predictor FILE or "
            "--predictor ID --predictor-checkpoint FILE"
        )
    import pvtpp

    kwargs: dict[str, Any] = {} if checkpoint is None else {"checkpoint": str(checkpoint)}
    pvtpp.load_predictor(predictor, fps=30.0, **kwargs)
    return lambda fps: pvtpp.load_predictor(predictor, fps=fps, **kwargs)


#: where :func:`run_to_dir` writes the ground truth a run ran on, inside the run's folder
GT_FOLDER = "gt"


def run_to_dir(
    dataset: str,
    tracker: str,
    out_root: str | Path,
    predictor: str = "none",
    latency: str = "measured",
    fps: float = 30.0,
    seed: int = 0,
    name: str | None = None,
    raw_format: Literal["jsonl", "pkl"] = "jsonl",
    sequences: Sequence[str] | None = None,
    tracker_config: str | None = None,
    overrides: Sequence[str] = (),
    tracker_checkpoint: str | None = None,
    dataset_format: str | None = None,
    synthetic_sequences: int = 8,
    synthetic_frames: int = 300,
    predictor_checkpoint: str | None = None,
) -> Path:
    """Run ``tracker`` (+ ``predictor``) over the dataset; write ``out_root/<name>/<video>.<fmt>``
    and the ground truth the run used as a plain folder ``out_root/<name>/gt/<video>.txt`` (what
    ``bench eval --gt`` reads; ``bench eval --raw`` ignores the sub-folder). The tracker, its
    config, the predictor and the latency are resolved before the dataset is opened or generated."""
    from pvtpp.config import load_config
    from pvtpp.registries import TRACKERS

    cls = TRACKERS.load(tracker)
    cfg = None
    config_class = getattr(cls, "config_class", None)
    if config_class is not None:
        cfg = load_config(config_class, tracker_config, overrides)
    elif tracker_config or overrides:
        raise ValueError(f"tracker {tracker!r} takes no config (--tracker-config / --set)")
    make_predictor = predictor_factory(predictor, predictor_checkpoint)
    timing, latency_name = _timing(latency)
    ds = open_any_dataset(dataset, dataset_format, synthetic_sequences, synthetic_frames, seed)
    if sequences:
        ds = ds.subset(sequences)
    if not getattr(cls, "needs_frame_index", False):
        from pvtpp.trackers.evaluate import require_images

        require_images(ds, dataset, f"tracker {tracker!r}")
    name = name or f"{tracker}+{predictor_label(predictor, predictor_checkpoint)}@{latency_name}"
    runner = OnlineRunner(
        tracker_factory_for(tracker, cfg, tracker_checkpoint),
        timing,
        make_predictor,
        RunConfig(fps=fps, seed=seed),
        name=name,
    )
    out = Path(out_root) / name
    run_dataset(runner, ds, out, raw_format)
    write_gt_folder(ds, out / GT_FOLDER)
    return out


def write_gt_folder(dataset: Dataset, folder: str | Path) -> Path:
    """Write the dataset's annotations as a plain ``<video>.txt`` folder (what ``--gt`` accepts)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for s in dataset:
        np.savetxt(folder / f"{s.name}.txt", s.gt_xywh, fmt="%.17g", delimiter=",")
    if dataset.attribute_names:
        import json

        (folder / "attributes.json").write_text(json.dumps({s.name: sorted(s.attributes) for s in dataset}))
    return folder


#: (latency profile, predictors) combinations the demo runs with the gt-noise tracker
DEMO_PROFILES = ("fixed-10ms", "xavier-siamrpn-mobile", "xavier-siammask", "xavier-siamrpn-r50")
DEMO_PREDICTORS = ("none", "kf", "pvtpp-m")


def _single_threaded(factory: Callable[[float], Predictor] | None) -> Callable[[float], Predictor] | None:
    """Wrap a predictor factory so that torch (if the predictor pulled it in) runs on one thread:
    one small network call at a time gains nothing from intra-op threads, and on a loaded 2-core
    box they make it ~17x slower."""
    if factory is None:
        return None

    def make(fps: float) -> Predictor:
        pred = factory(fps)
        torch = sys.modules.get("torch")
        if torch is not None and torch.get_num_threads() != 1:
            torch.set_num_threads(1)
        return pred

    return make


def demo(out: Path, n_sequences: int = 8, n_frames: int = 300, seed: int = 0) -> dict[str, Any]:
    """The e-LAE demo: synthetic dataset, gt-noise tracker under several latency profiles, each
    without and with every demo predictor that is registered; raw results on disk; report + plot."""
    from pvtpp.bench.latency import resolve_profile
    from pvtpp.data.synthetic import make_synthetic
    from pvtpp.registries import PREDICTORS
    from pvtpp.trackers.gt_noise import GtNoiseConfig

    out = Path(out)
    ds = make_synthetic(n_sequences=n_sequences, n_frames=n_frames, seed=seed)
    gt_dir = write_gt_folder(ds, out / "synthetic")
    raw_root = out / "raw"
    predictors = []
    for p in DEMO_PREDICTORS:
        if p == "none" or p in PREDICTORS:
            predictors.append(p)
        else:
            log.info("demo: predictor %r is not registered; skipped", p)
    cfg = GtNoiseConfig(center_noise=0.03, size_noise=0.03, drift=0.01, dropout_prob=0.002, seed=seed)
    factories = {p: _single_threaded(predictor_factory_for(p)) for p in predictors}
    for prof_id in DEMO_PROFILES:
        prof = resolve_profile(prof_id)
        for pred in predictors:
            name = f"gt-noise+{pred}@{prof.id}"
            runner = OnlineRunner(
                tracker_factory_for("gt-noise", cfg),
                EmulatedTiming(prof),
                factories[pred],
                RunConfig(fps=ds.sequences[0].fps, seed=seed),
                name=name,
            )
            run_dataset(runner, ds, raw_root / name, "jsonl")
    report = evaluate_dirs(
        ScoringInputs(gt_dir, raw_root), out / "elae.json", plot=out / "elae.png", csv_path=out / "elae.csv"
    )
    return report
