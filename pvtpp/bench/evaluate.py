"""e-LAE evaluation: pair every tracker's raw results with the ground truth and score them.

``evaluate_raw`` scores in-memory raw results; ``load_raw_dir`` reads ``<raw>/<tracker>/<video>.pkl``
or ``.jsonl`` (one file per video; a missing video, an extra file, or two files for one video is an
error naming them). Dataset figures are means over sequences; mAUC / mDP are means over σ.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from pvtpp.bench.metrics import DP_INDEX, batch_curves
from pvtpp.bench.pairing import default_sigmas, pair_changes, query_times
from pvtpp.bench.rawio import read_raw
from pvtpp.data.base import Dataset
from pvtpp.records.raw import RawSequence

__all__ = ["EvalError", "SequenceScore", "TrackerScore", "evaluate_raw", "load_raw_dir"]

log = logging.getLogger(__name__)

RAW_SUFFIXES = (".pkl", ".jsonl")


class EvalError(ValueError):
    """Raw results that do not fit the dataset (missing or extra videos, wrong fps, ...)."""


@dataclass(frozen=True, eq=False)
class SequenceScore:
    video: str
    success: np.ndarray  # (S, 21)
    precision: np.ndarray  # (S, 51)

    @property
    def auc(self) -> np.ndarray:
        return self.success.mean(axis=1)

    @property
    def dp(self) -> np.ndarray:
        return self.precision[:, DP_INDEX]


@dataclass(frozen=True, eq=False)
class TrackerScore:
    tracker: str
    sigmas: np.ndarray
    sequences: dict[str, SequenceScore]
    attributes: dict[str, list[str]] = field(default_factory=dict)  # attribute -> videos
    warnings: list[str] = field(default_factory=list)

    def _mean(self, videos: list[str]) -> tuple[np.ndarray, np.ndarray]:
        succ = np.mean([self.sequences[v].success for v in videos], axis=0)
        prec = np.mean([self.sequences[v].precision for v in videos], axis=0)
        return succ, prec

    def curves(self, videos: list[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Mean success ``(S, 21)`` and precision ``(S, 51)`` curves over ``videos`` (all by default)."""
        return self._mean(videos if videos is not None else list(self.sequences))

    def summary(self, videos: list[str] | None = None) -> dict[str, Any]:
        succ, prec = self.curves(videos)
        auc, dp = succ.mean(axis=1), prec[:, DP_INDEX]
        return {"auc": auc.tolist(), "dp": dp.tolist(), "mAUC": float(auc.mean()), "mDP": float(dp.mean())}

    def to_json(self) -> dict[str, Any]:
        out = self.summary()
        out["sequences"] = {
            v: {"auc": s.auc.tolist(), "dp": s.dp.tolist()} for v, s in self.sequences.items()
        }
        succ, prec = self.curves()
        out["success_curve"] = succ.tolist()
        out["precision_curve"] = prec.tolist()
        out["attributes"] = {
            a: {**self.summary(vs), "n_sequences": len(vs)} for a, vs in sorted(self.attributes.items()) if vs
        }
        if self.warnings:
            out["warnings"] = list(self.warnings)
        return out


def evaluate_raw(
    dataset: Dataset,
    tracker: str,
    raws: Mapping[str, RawSequence],
    sigmas: np.ndarray | None = None,
    fps: float = 30.0,
    strict_precision: bool = False,
    use_forecasts: bool = True,
) -> TrackerScore:
    """Score one tracker's raw results (``raws[video]``) on every sequence of ``dataset``."""
    sig = default_sigmas() if sigmas is None else np.asarray(sigmas, dtype=np.float64)
    raws = _official_names(dataset, tracker, raws)
    missing = [s.name for s in dataset if s.name not in raws]
    if missing:
        raise EvalError(
            f"tracker {tracker!r}: no raw results for {len(missing)} video(s): {', '.join(missing[:10])}"
        )
    extra = sorted(set(raws) - set(dataset.names()))
    if extra:
        raise EvalError(
            f"tracker {tracker!r}: raw results for videos not in {dataset.name}: {', '.join(extra[:10])}"
        )
    warnings: list[str] = []
    items = []
    query = query_times(max(s.n_frames for s in dataset), sig, fps)
    for seq in dataset:
        raw = raws[seq.name]
        if raw.truncated_tail:
            warnings.append(f"{raw.source}: truncated last record ignored")
        if abs(raw.fps - fps) > 1e-9 and raw.meta.get("layout") not in ("official", "official-predictive"):
            raise EvalError(
                f"{raw.source}: video {seq.name!r}: results recorded at {raw.fps} fps, evaluating at {fps}"
            )
        visible = _follow_phase_only(seq.visible, seq.n_frames, raw)
        items.append((seq.gt_xywh, pair_changes(raw, seq.n_frames, sig, fps, use_forecasts, query), visible))
    curves = batch_curves(items, strict=strict_precision)
    scores = {seq.name: SequenceScore(seq.name, s, p) for seq, (s, p) in zip(dataset, curves)}
    attrs = {a: [s.name for s in dataset.with_attribute(a)] for a in dataset.attribute_names}
    return TrackerScore(tracker, sig, scores, attrs, warnings)


#: a raw sequence's ``meta`` key: the inclusive frame range a flight followed its target
#: (a mission's summary.json ``frames.eval_first..eval_last``); only those frames are scored
EVAL_FRAMES_KEY = "eval_frames"
#: beside ``<video>.jsonl`` in a raw folder: the mission's summary.json, read for its follow phase
SUMMARY_SUFFIX = ".summary.json"


def _follow_phase_only(visible: np.ndarray | None, n_frames: int, raw: RawSequence) -> np.ndarray | None:
    """``visible`` restricted to the flight's follow phase when the raw sequence knows it."""
    frames = raw.meta.get(EVAL_FRAMES_KEY)
    if frames is None:
        return visible
    lo, hi = (int(v) for v in frames)
    idx = np.arange(n_frames)
    keep = (idx >= lo) & (idx <= hi)
    log.info("%s: scoring the follow phase only (frames %d-%d)", raw.source or raw.video, lo, hi)
    return keep if visible is None else keep & np.asarray(visible, dtype=bool)


def _with_follow_phase(raw: RawSequence, raw_path: Path) -> RawSequence:
    """A flight log with its mission's summary beside it (``<video>.summary.json``): the summary's
    follow phase goes into ``meta[EVAL_FRAMES_KEY]``."""
    summary = raw_path.with_name(raw_path.stem + SUMMARY_SUFFIX)
    if EVAL_FRAMES_KEY in raw.meta or not summary.is_file():
        return raw
    from pvtpp.bench.flight_score import follow_phase

    frames, _ = follow_phase(summary)
    if frames is None:
        return raw
    return replace(raw, meta={**raw.meta, EVAL_FRAMES_KEY: list(frames)})


def _official_names(
    dataset: Dataset, tracker: str, raws: Mapping[str, RawSequence]
) -> Mapping[str, RawSequence]:
    """The official pairing names a video's pickle after its annotation file's stem, so UAVDT raw
    results are ``<video>_gt.pkl``; map such names onto the dataset's video names."""
    names = set(dataset.names())
    renamed = {
        k[: -len("_gt")]: k
        for k in raws
        if k not in names and k.endswith("_gt") and k[: -len("_gt")] in names
    }
    if not renamed:
        return raws
    clash = sorted(v for v in renamed if v in raws)
    if clash:
        raise EvalError(f"tracker {tracker!r}: raw results for both {clash[0]!r} and {clash[0] + '_gt'!r}")
    log.info(
        "tracker %r: %d raw files named <video>_gt (official UAVDT naming) mapped to videos",
        tracker,
        len(renamed),
    )
    back = {v: k for k, v in renamed.items()}
    return {back.get(k, k): (r.with_names(video=back[k]) if k in back else r) for k, r in raws.items()}


def load_raw_dir(raw_dir: str | Path, fps: float = 30.0) -> dict[str, dict[str, RawSequence]]:
    """``{tracker: {video: raw}}`` from ``raw_dir/<tracker>/<video>.{pkl,jsonl}``."""
    root = Path(raw_dir)
    if not root.is_dir():
        raise EvalError(f"{root}: raw-results folder does not exist")
    trackers = sorted(d for d in root.iterdir() if d.is_dir())
    if not trackers:
        raise EvalError(f"{root}: no <tracker>/ sub-folders")
    out: dict[str, dict[str, RawSequence]] = {}
    for d in trackers:
        files = sorted(p for p in d.iterdir() if p.is_file() and p.suffix in RAW_SUFFIXES)
        others = sorted(
            p.name
            for p in d.iterdir()
            if p.is_file() and p.suffix not in RAW_SUFFIXES and not p.name.endswith(SUMMARY_SUFFIX)
        )
        if others:
            log.info("%s: ignoring files that are not raw results: %s", d, ", ".join(others[:5]))
        if not files:
            raise EvalError(f"{d}: no <video>.pkl or <video>.jsonl files")
        videos: dict[str, RawSequence] = {}
        for p in files:
            if p.stem in videos:
                raise EvalError(f"{d}: two raw files for video {p.stem!r} (.pkl and .jsonl)")
            videos[p.stem] = _with_follow_phase(read_raw(p, tracker=d.name, fps=fps), p)
        out[d.name] = videos
    return out
