"""Reports: the e-LAE JSON (the schema scripts rely on), a CSV table, and a text table for the CLI.

JSON::

    {"fps": 30, "sigmas": [...], "dataset": "...", "strict_precision": false,
     "trackers": {"<tracker>": {"auc": [per σ], "dp": [per σ], "mAUC": x, "mDP": y,
                                "sequences": {"<video>": {"auc": [per σ], "dp": [per σ]}},
                                "success_curve": [per σ: 21], "precision_curve": [per σ: 51],
                                "attributes": {"<attr>": {"auc", "dp", "mAUC", "mDP", "n_sequences"}}}}}
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from pvtpp.bench.evaluate import TrackerScore

__all__ = ["build_report", "format_table", "write_csv", "write_json"]


def build_report(
    scores: Iterable[TrackerScore], fps: float, dataset: str = "", strict_precision: bool = False
) -> dict[str, Any]:
    scores = list(scores)
    sig = scores[0].sigmas if scores else np.zeros(0)
    return {
        "fps": fps,
        "sigmas": [round(float(s), 10) for s in sig],
        "dataset": dataset,
        "strict_precision": strict_precision,
        "trackers": {s.tracker: s.to_json() for s in scores},
    }


def write_json(report: dict[str, Any], path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=1))
    return path


def _at(values: list[float], sigmas: list[float], s: float) -> float | str:
    for v, sig in zip(values, sigmas):
        if abs(sig - s) < 1e-9:
            return round(v, 4)
    return ""


def _rows(report: dict[str, Any]) -> list[list[Any]]:
    sig = report["sigmas"]
    rows = []
    for name, t in sorted(report["trackers"].items(), key=lambda kv: -kv[1]["mAUC"]):
        subsets = [("ALL", t, len(t["sequences"]))] + [
            (a, v, v["n_sequences"]) for a, v in t["attributes"].items()
        ]
        for subset, v, n in subsets:
            rows.append(
                [
                    name,
                    subset,
                    n,
                    round(v["mAUC"], 4),
                    round(v["mDP"], 4),
                    *(_at(v["auc"], sig, s) for s in (0.0, 0.5, 1.0)),
                    *(_at(v["dp"], sig, s) for s in (0.0, 0.5, 1.0)),
                ]
            )
    return rows


HEADER = [
    "tracker",
    "subset",
    "n_sequences",
    "mAUC",
    "mDP",
    "AUC@La0",
    "AUC@La0.5",
    "AUC@La1",
    "DP@La0",
    "DP@La0.5",
    "DP@La1",
]


def write_csv(report: dict[str, Any], path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEADER)
        w.writerows(_rows(report))
    return path


def format_table(report: dict[str, Any]) -> str:
    rows = [r for r in _rows(report) if r[1] == "ALL"]
    cols = [HEADER[0], *HEADER[3:]]
    body = [[r[0], *r[3:]] for r in rows]
    widths = [max(len(str(x)) for x in col) for col in zip(cols, *body)]
    line = lambda r: "  ".join(str(x).ljust(w) for x, w in zip(r, widths))  # noqa: E731
    return "\n".join([line(cols), line(["-" * w for w in widths]), *(line(r) for r in body)])
