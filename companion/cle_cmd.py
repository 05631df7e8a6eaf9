"""``companion cle``: centre-location error of a flight log against an annotation file, or of a
mission against its own ``ground_truth.jsonl`` (the numbers of its summary.json)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from pvtpp.cliutil import DeprecatedAlias

if TYPE_CHECKING:
    from pvtpp.records.flightlog import FlightRecord


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "cle",
        help="score a flight log: CLE summary and a CLE-over-time plot",
        description=(
            "CLE (px) of a flight log. With --mission DIR (or --gt DIR/ground_truth.jsonl), a mission's "
            "follow phase scored as its summary.json scores it (the frames eval_first..eval_last, the "
            "same pairing: the same cle_mean_px / dp20 / auc). With --gt FILE.txt, against a UAV123-style "
            "annotation file (one x,y,w,h line per frame, NaN for absent); without --gt, the ground truth "
            "recorded live in the log (simulation)."
        ),
    )
    p.add_argument(
        "--mission", metavar="DIR", help="a mission's run folder (flight log, ground truth, summary)"
    )
    p.add_argument("--log", help="flight log (JSON lines; default with --mission: DIR/flight_log.jsonl)")
    p.add_argument(
        "--gt",
        help="a mission's ground_truth.jsonl, or an annotation file (frame i is line i, 0-based)",
    )
    p.add_argument(
        "--summary",
        help="the mission's summary.json: its follow phase is scored (default: next to a ground_truth.jsonl)",
    )
    p.add_argument(
        "--out",
        metavar="FILE.json",
        help="write the summary as JSON here, and the CLE-over-time plot beside it (FILE.png; "
        "without --out the plot is LOG with .cle.png)",
    )
    p.add_argument("--json", action=DeprecatedAlias, new="--out FILE.json", help=argparse.SUPPRESS)
    p.add_argument(
        "--plot", action=DeprecatedAlias, new="--out (the plot is written beside it)", help=argparse.SUPPRESS
    )
    p.set_defaults(func=main)


def _outputs(args: argparse.Namespace) -> tuple[Path | None, Path | None]:
    """The JSON summary and plot paths: ``--out FILE.json`` (plot beside it), or the old spellings."""
    json_path = Path(args.out) if args.out else (Path(args.json) if args.json else None)
    plot = Path(args.plot) if args.plot else (json_path.with_suffix(".png") if args.out else None)
    return json_path, plot


def main(args: argparse.Namespace) -> int:
    from pvtpp.bench.cle import read_annotations, rescore, summarize_cle
    from pvtpp.data.base import DatasetError
    from pvtpp.records.flightlog import read_flight_log
    from pvtpp.records.raw import RawFormatError

    if args.mission is not None or (args.gt or "").endswith(".jsonl"):
        return _mission_main(args)
    if args.log is None:
        print("companion cle: give --log LOG or --mission DIR")
        return 2
    try:
        flight = read_flight_log(args.log)
        records = flight.records
        if args.gt:
            records = rescore(records, read_annotations(args.gt))
    except (RawFormatError, DatasetError) as exc:
        print(f"companion cle: {exc}")
        return 2
    if flight.truncated_tail:
        print("note: the log's last line was partial (the writer stopped mid-record) and was dropped")
    s = summarize_cle(records)
    if s.n_scored == 0:
        print(f"companion cle: no record of {args.log} has ground truth to score against")
        return 1
    print(f"records            {s.n_records}")
    print(f"scored             {s.n_scored}")
    print(f"mean CLE (raw)     {s.mean_cle_px:.2f} px")
    print(f"median CLE (raw)   {s.median_cle_px:.2f} px")
    print(f"DP@20 (raw)        {s.dp20:.3f}")
    print(f"mean CLE (used)    {s.mean_cle_pred_px:.2f} px")
    print(f"DP@20 (used)       {s.dp20_pred:.3f}")
    json_path, plot = _outputs(args)
    plot = plot or Path(args.log).with_suffix(".cle.png")
    plot_cle(records, plot, title=f"CLE over time: {Path(args.log).name}")
    print(f"plot               {plot}")
    if json_path is not None:
        json_path.write_text(json.dumps(s.as_dict(), indent=2))
        print(f"json               {json_path}")
    return 0


def _mission_main(args: argparse.Namespace) -> int:
    """Score a mission's follow phase from its own files, through the summary's code path."""
    from pvtpp.bench.flight_score import score_mission
    from pvtpp.records.mission import FLIGHT_LOG, GROUND_TRUTH, SUMMARY
    from pvtpp.records.raw import RawFormatError

    folder = Path(args.mission) if args.mission else Path(args.gt).parent
    gt = Path(args.gt) if args.gt else folder / GROUND_TRUTH
    log_path = Path(args.log) if args.log else folder / FLIGHT_LOG
    summary = Path(args.summary) if args.summary else folder / SUMMARY
    if not summary.is_file():
        if args.summary:
            print(f"companion cle: {summary} does not exist")
            return 2
        print(f"note: no {summary}: every recorded frame is scored (the summary scores the follow phase)")
        summary = None
    try:
        s = score_mission(gt, log_path, summary)
    except (OSError, RawFormatError, ValueError, KeyError) as exc:
        print(f"companion cle: {exc}")
        return 2
    if s.in_view == 0:
        print(
            f"companion cle: no frame of {gt} in frames {s.eval_first}-{s.eval_last} has the target in view"
        )
        return 1
    print(
        f"frames             {s.eval_first}-{s.eval_last} ({'follow phase of ' + str(summary) if summary else 'all'})"
    )
    print(f"evaluated          {s.evaluated} ({s.in_view} in view)")
    print(f"mean CLE           {s.cle_mean_px:.2f} px")
    print(f"median CLE         {s.cle_median_px:.2f} px")
    print(f"DP@20              {s.dp20:.3f}")
    print(f"AUC                {s.auc:.3f}")
    json_path, _ = _outputs(args)
    if json_path is not None:
        json_path.write_text(json.dumps(s.as_dict(), indent=2))
        print(f"json               {json_path}")
    return 0


def plot_cle(records: Sequence[FlightRecord], path: str | Path, title: str = "CLE over time") -> Path:
    """CLE over time of the raw tracker box and of the box the controller used, as a PNG."""
    from pvtpp.bench.plots import CleSeries
    from pvtpp.bench.plots import plot_cle as plot_series

    raw = [r for r in records if r.cle_px is not None]
    used = [r for r in records if r.cle_pred_px is not None]
    return plot_series(
        [
            CleSeries("raw tracker box vs its frame", [r.t_done_s for r in raw], [r.cle_px for r in raw]),
            CleSeries(
                "controller's (predicted) box vs frame at use",
                [r.t_done_s for r in used],
                [r.cle_pred_px for r in used],
            ),
        ],
        path,
        title,
    )
