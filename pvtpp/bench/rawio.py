"""Raw tracking results on disk: this project's JSON lines (``<video>.jsonl``) or the official
toolkit's pickles (``<tracker>/<video>.pkl``), chosen by suffix.

The record types and the reader are :mod:`pvtpp.records.flightlog` (a flight log is a raw-results
file), the line format and the writer :mod:`pvtpp.records.jsonl`, the pickles
:mod:`pvtpp.records.official`; this module reads and writes a whole :class:`RawSequence`.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from pvtpp.records.flightlog import read_flight_log
from pvtpp.records.jsonl import RecordWriter, forecast_entry, prediction_line, result_line
from pvtpp.records.official import read_official_pickle
from pvtpp.records.raw import RawFormatError, RawSequence

__all__ = ["read_raw", "read_raw_jsonl", "write_raw_jsonl"]


def read_raw_jsonl(path: str | Path, allow_truncated: bool = True) -> RawSequence:
    """Read a JSON-lines raw-results file (a flight log included) as the benchmark scores it."""
    return read_flight_log(path, require_header=True, allow_truncated=allow_truncated).to_raw()


def write_raw_jsonl(raw: RawSequence, path: str | Path) -> Path:
    """Write ``raw`` as JSON lines (forecasts go into the result record they were based on, if any;
    the others follow the results as ``prediction`` records, then ``raw.other_records``)."""
    path = Path(path)
    rows = {int(f): k for k, f in enumerate(raw.frame_index)}
    by_based: dict[int, list[int]] = defaultdict(list)
    loose: list[int] = []
    for j, b in enumerate(raw.forecast_based_on):
        (by_based[int(b)] if int(b) in rows else loose).append(j)
    with RecordWriter(path, raw.video, raw.tracker, raw.fps, raw.meta) as w:
        for k in range(raw.n_results):
            preds = [
                forecast_entry(raw.forecast_target[j], raw.forecast_boxes_xywh[j], raw.forecast_t_made_s[j])
                for j in by_based.get(int(raw.frame_index[k]), [])
            ]
            w.write_line(
                result_line(
                    raw.frame_index[k],
                    raw.t_start_s[k],
                    raw.t_done_s[k],
                    raw.boxes_xywh[k],
                    raw.scores[k],
                    preds,
                )
            )
        for j in loose:
            w.write_line(
                prediction_line(
                    raw.forecast_target[j],
                    raw.forecast_boxes_xywh[j],
                    raw.forecast_t_made_s[j],
                    raw.forecast_based_on[j],
                )
            )
        for rec in raw.other_records:
            w.write_line(rec)
    return path


def read_raw(path: str | Path, tracker: str | None = None, fps: float = 30.0) -> RawSequence:
    """Read a raw file by its suffix: ``.pkl`` (official) or ``.jsonl`` (this project's)."""
    path = Path(path)
    if path.suffix == ".pkl":
        return read_official_pickle(path, tracker=tracker, fps=fps)
    if path.suffix == ".jsonl":
        return read_raw_jsonl(path)
    raise RawFormatError(f"{path}: unknown raw-result suffix (expected .pkl or .jsonl)")
