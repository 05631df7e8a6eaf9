"""`mission compare SPEC --predictors none,kf,pvtpp-m [--latency ...] --out DIR`.

Flies the same mission (same seed) once per predictor (and per latency, if several are given),
each in ``DIR/<predictor>@<latency>/``, then writes ``DIR/comparison.csv``, ``DIR/comparison.md``
and ``DIR/comparison.png`` (bar charts of CLE, DP@20 and AUC). In lockstep every run is exactly
reproducible, so differences are the predictors', not the machine's.
"""

from __future__ import annotations

import argparse
import csv
import logging
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from missions.spec import LatencyChoice, MissionSpec, with_latency, with_predictor

__all__ = [
    "TABLE_COLUMNS",
    "RunRequest",
    "add_parser",
    "compare",
    "plot_comparison",
    "run_label",
    "write_table",
]

log = logging.getLogger(__name__)

#: summary fields shown in comparison / sweep tables, in order
TABLE_COLUMNS = (
    "cle_mean_px",
    "cle_median_px",
    "dp20",
    "auc",
    "target_in_view_ratio",
    "lost_events",
    "follow_distance_rmse_m",
    "latency_ms.median",
    "latency_ms.p90",
)


@dataclass(frozen=True)
class RunRequest:
    """One mission run of a comparison or sweep grid."""

    spec: MissionSpec
    out_dir: Path
    index: int  # position in the grid (used to give parallel runs distinct ports)


#: run function: (request) -> summary dict; the default flies the real processes
RunFn = Callable[[RunRequest], Mapping[str, Any]]


def run_label(spec: MissionSpec) -> str:
    return f"{spec.predictor.name}@{spec.latency_spec.label}"


def _get(summary: Mapping[str, Any], dotted: str) -> Any:
    node: Any = summary
    for part in dotted.split("."):
        if not isinstance(node, Mapping):
            return None
        node = node.get(part)
    return node


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 10 else f"{v:.2f}"
    return str(v)


def table_rows(results: Sequence[tuple[MissionSpec, Mapping[str, Any]]]) -> list[dict[str, Any]]:
    rows = []
    for spec, s in results:
        row: dict[str, Any] = {
            "mission": spec.name,
            "scenario": spec.scenario,
            "seed": spec.seed,
            "predictor": spec.predictor.name,
            "latency": spec.latency_spec.label,
        }
        for col in TABLE_COLUMNS:
            row[col] = _get(s, col)
        f = s.get("failure")
        row["failure"] = (
            "" if not f else (f.get("kind", "failed") + (f":{f['process']}" if f.get("process") else ""))
        )
        rows.append(row)
    return rows


def write_table(rows: Sequence[Mapping[str, Any]], csv_path: Path, md_path: Path, title: str) -> None:
    """The same rows as CSV and as a markdown table."""
    if not rows:
        raise ValueError("no results to tabulate")
    cols = list(rows[0].keys())
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in cols})
    lines = [f"# {title}", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_fmt(r[k]) for k in cols) + " |" for r in rows]
    md_path.write_text("\n".join(lines) + "\n")


def plot_comparison(rows: Sequence[Mapping[str, Any]], path: Path, title: str) -> Path:
    """Bars of mean CLE, DP@20 and AUC per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    latencies = {r["latency"] for r in rows}
    if len(latencies) == 1:  # one latency: name it once in the title, keep the bar labels short
        labels = [str(r["predictor"]) for r in rows]
        title = f"{title}, latency {next(iter(latencies))}"
    else:
        labels = [f"{r['predictor']}\n{r['latency']}" for r in rows]
    metrics = (
        ("cle_mean_px", "mean CLE (px, lower is better)"),
        ("dp20", "DP@20 px"),
        ("auc", "success AUC"),
    )
    fig, axes = plt.subplots(1, 3, figsize=(4 + 1.2 * len(rows) * 1.5, 3.6))
    for ax, (key, name) in zip(axes, metrics):
        vals = [r[key] if r[key] is not None else 0.0 for r in rows]
        bars = ax.bar(range(len(rows)), vals, color=[f"C{i}" for i in range(len(rows))])
        for b, v in zip(bars, vals):
            ax.annotate(f"{v:.3g}", (b.get_x() + b.get_width() / 2, v), ha="center", va="bottom", fontsize=7)
        ax.set_xticks(range(len(rows)))
        ax.set_xticklabels(labels, fontsize=7, rotation=0 if len(latencies) == 1 else 25, ha="center")
        ax.set_title(name, fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def grid(
    spec: MissionSpec, predictors: Sequence[str], latencies: Sequence[LatencyChoice]
) -> list[MissionSpec]:
    out = []
    for lat in latencies or [spec.latency_spec]:
        for p in predictors:
            out.append(with_predictor(with_latency(spec, lat), p))
    return out


def default_run_fn(base_ports: int = 14540, zenoh_base: int = 7447, **opts: Any) -> RunFn:
    """Fly with the real processes; run ``i`` of a grid uses its own block of ports."""

    def run(req: RunRequest) -> Mapping[str, Any]:
        from missions.launch import RunnerOptions, RunnerPorts
        from missions.runner import run_mission

        ports = RunnerPorts.block(base_ports + 10 * req.index, zenoh_base + req.index)
        return run_mission(req.spec, req.out_dir, RunnerOptions(ports=ports, **opts)).summary

    return run


def compare(
    spec: MissionSpec,
    predictors: Sequence[str],
    out_dir: str | Path,
    latencies: Sequence[LatencyChoice] = (),
    run_fn: RunFn | None = None,
) -> list[dict[str, Any]]:
    """Fly the grid one run after the other; write the table and chart; return the rows."""
    out = Path(out_dir)
    specs = grid(spec, predictors, latencies)
    run_fn = run_fn or default_run_fn()
    results = []
    for i, s in enumerate(specs):
        label = run_label(s)
        log.info("run %d/%d: %s", i + 1, len(specs), label)
        summary = run_fn(RunRequest(s, out / label, 0))
        results.append((s, summary))
    rows = table_rows(results)
    title = f"{spec.name} ({spec.scenario}, seed {spec.seed}, {spec.duration_s:g} s, {spec.clock})"
    write_table(rows, out / "comparison.csv", out / "comparison.md", title)
    plot_comparison(rows, out / "comparison.png", title)
    return rows


def parse_list(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError("expected a comma-separated list")
    return items


def parse_latencies(text: str | None) -> list[LatencyChoice]:
    return [] if not text else [LatencyChoice.parse(t) for t in parse_list(text)]


def check_grid(specs: Sequence[MissionSpec], source: str) -> None:
    from missions.spec import validate_spec

    for s in specs:
        validate_spec(s, f"{source} [{run_label(s)}]")


def _cmd(args: argparse.Namespace) -> int:
    from missions.runner import load_and_validate, options_from_args
    from pvtpp.config import ConfigError

    try:
        spec = load_and_validate(args.spec, args.set)
        lats = parse_latencies(args.latency)
        check_grid(grid(spec, args.predictors, lats), args.spec)
    except (ConfigError, argparse.ArgumentTypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    opts = options_from_args(args)

    def run(req: RunRequest) -> Mapping[str, Any]:
        from missions.runner import run_mission

        return run_mission(req.spec, req.out_dir, opts).summary

    rows = compare(spec, args.predictors, args.out, lats, run)
    print(Path(args.out, "comparison.md").read_text())
    return 1 if any(r["failure"] for r in rows) else 0


def add_parser(subparsers) -> None:
    from missions.runner import add_runner_arguments

    p = subparsers.add_parser("compare", help="fly one mission per predictor (same seed) and compare them")
    p.add_argument("spec", help="mission YAML file")
    p.add_argument("--predictors", type=parse_list, required=True, help="comma-separated predictor ids")
    p.add_argument("--latency", default=None, help="comma-separated latencies: profile ids or e.g. 45ms")
    p.add_argument("--out", required=True, help="output directory")
    add_runner_arguments(p)
    p.set_defaults(func=_cmd)
