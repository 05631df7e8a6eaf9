"""`mission compare SPEC --predictor none,kf,pvtpp-m [--latency ...] --out DIR [--jobs N]`.

Flies the same mission (same seed) once per predictor (and per latency, if several are given),
each in ``DIR/<predictor>@<latency>/``, then writes ``DIR/comparison.csv``, ``DIR/comparison.md``
and ``DIR/comparison.png`` (bar charts of CLE, DP@20 and AUC). In lockstep every run is exactly
reproducible, so differences are the predictors', not the machine's; that is also why up to
``--jobs`` runs fly at once (each in its own block of ports, :meth:`RunnerPorts.for_run`) with the
same results as one after the other.

Unless ``--no-zero-latency``, the mission is also flown once at zero latency without a predictor
(``DIR/none@0ms/``), the reference of the latency recovery: ``DIR/recovery.md`` / ``.csv``
(:mod:`missions.recovery`) and a fourth panel of ``comparison.png``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import logging
import os
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from missions.launch import RunnerOptions
from missions.report import QUALITY_COLUMNS
from missions.spec import LatencyChoice, MissionSpec, with_latency, with_predictor
from pvtpp.cliutil import parse_list

__all__ = [
    "TABLE_COLUMNS",
    "FlyRun",
    "RunRequest",
    "add_parser",
    "compare",
    "default_jobs",
    "plot_comparison",
    "run_label",
    "run_requests",
    "write_table",
    "zero_latency_spec",
]

log = logging.getLogger(__name__)

#: bar fills of the comparison chart, one per run (with its colour), so runs differ in grey print
HATCHES = ("", "//", "..", "xx", "\\\\", "--", "++", "oo", "||", "**")

#: summary fields shown in comparison / sweep tables, in order
TABLE_COLUMNS = (
    "cle_mean_px",
    "cle_median_px",
    *QUALITY_COLUMNS,
    "wrong_object.time_s",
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


def plot_comparison(
    rows: Sequence[Mapping[str, Any]],
    path: Path,
    title: str,
    recovery: Sequence[float | None] | None = None,
) -> Path:
    """Bars of mean CLE, DP@20 and AUC per run; with ``recovery`` (one per row, a fraction) a
    fourth panel of the latency recovery in %."""
    from pvtpp.bench.plots import pyplot, save, series_styles

    plt = pyplot()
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
    columns = [[r[key] for r in rows] for key, _ in metrics]
    names = [name for _, name in metrics]
    if recovery is not None:
        columns.append([None if v is None else 100.0 * v for v in recovery])
        names.append("latency recovery (%)")
    fig, axes = plt.subplots(1, len(columns), figsize=(4 + 0.4 * len(columns) * len(rows) * 1.5, 3.6))
    styles = series_styles(len(rows))
    for ax, column, name in zip(axes, columns, names):
        vals = [v if v is not None else 0.0 for v in column]
        bars = ax.bar(range(len(rows)), vals, color=[s["color"] for s in styles], edgecolor="black")
        for b, hatch in zip(bars, HATCHES * (1 + len(rows) // len(HATCHES))):
            b.set_hatch(hatch)  # told apart without colour too
        for b, v in zip(bars, vals):
            ax.annotate(f"{v:.3g}", (b.get_x() + b.get_width() / 2, v), ha="center", va="bottom", fontsize=7)
        ax.set_xticks(range(len(rows)))
        ax.set_xticklabels(labels, fontsize=7, rotation=0 if len(latencies) == 1 else 25, ha="center")
        ax.set_title(name, fontsize=9)
        ax.set_ylim(bottom=0.0)
    fig.suptitle(title, fontsize=10)
    return save(fig, path)


def grid(
    spec: MissionSpec, predictors: Sequence[str], latencies: Sequence[LatencyChoice]
) -> list[MissionSpec]:
    out = []
    for lat in latencies or [spec.latency_spec]:
        for p in predictors:
            out.append(with_predictor(with_latency(spec, lat), p))
    return out


@dataclass(frozen=True)
class FlyRun:
    """The run function that flies with the real processes, run ``i`` of a grid on
    ``opts.ports.for_run(i)`` (a value, so that worker processes can receive it)."""

    opts: RunnerOptions = dataclasses.field(default_factory=RunnerOptions)

    def __call__(self, req: RunRequest) -> Mapping[str, Any]:
        from missions.runner import run_mission

        opts = dataclasses.replace(self.opts, ports=self.opts.ports.for_run(req.index))
        return run_mission(req.spec, req.out_dir, opts).summary


def default_run_fn(base_ports: int = 14540, zenoh_base: int = 7447, **opts: Any) -> RunFn:
    """Fly with the real processes; run ``i`` of a grid uses its own block of ports."""
    from missions.launch import RunnerPorts

    return FlyRun(RunnerOptions(ports=RunnerPorts.block(base_ports, zenoh_base), **opts))


def default_jobs() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _worker_logging(level: int) -> None:  # runs in each worker process
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def _warm_plotting() -> threading.Thread:
    """Import matplotlib in a thread while this process only waits for its workers' flights, so
    that the comparison chart at the end does not wait for the import."""

    def warm() -> None:
        try:
            from pvtpp.bench.plots import pyplot

            pyplot()
        except Exception as exc:  # plot_comparison imports it again and reports it there
            log.debug("plotting imports: %s", exc)

    th = threading.Thread(target=warm, name="plotting-imports", daemon=True)
    th.start()
    return th


def run_requests(
    requests: Sequence[RunRequest],
    run_fn: RunFn,
    jobs: int = 1,
    then: Callable[[list[Mapping[str, Any]]], None] | None = None,
) -> list[Mapping[str, Any]]:
    """The summaries of ``requests`` (in their order): one after the other in this process when
    ``jobs`` is 1, else in up to ``jobs`` worker processes (``run_fn`` and the requests must then
    pickle: a module-level function or a value such as :class:`FlyRun`). A worker that raises is
    recorded as a failed run (``failure.kind`` ``worker-error``), not lost.

    ``then`` (optional) is called with the summaries as soon as all are in, while the workers may
    still be finishing (drawing a run's plots in the background): the two overlap."""
    if jobs <= 1 or len(requests) <= 1:
        out = []
        for i, req in enumerate(requests):
            log.info("run %d/%d: %s", i + 1, len(requests), req.out_dir.name)
            out.append(run_fn(req))
        if then is not None:
            then(out)
        return out
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    ctx = multiprocessing.get_context("spawn")  # no fork: this process may hold zenoh / socket threads
    workers = min(jobs, len(requests))
    log.info("%d runs in %d parallel worker processes", len(requests), workers)
    level = logging.getLogger().getEffectiveLevel()
    results: list[Mapping[str, Any]] = []
    warm = _warm_plotting() if then is not None else None
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_logging, initargs=(level,)) as pool:
        futures = [pool.submit(run_fn, req) for req in requests]
        for req, fut in zip(requests, futures):
            try:
                results.append(fut.result())
            except Exception as exc:  # e.g. a worker process that died
                log.error("run %s failed: %s", req.out_dir, exc)
                message = f"{type(exc).__name__}: {exc}"
                results.append({"failure": {"kind": "worker-error", "message": message}})
        if then is not None:
            if warm is not None:
                warm.join()
            then(results)
    return results


def zero_latency_spec(spec: MissionSpec) -> MissionSpec:
    """The recovery's reference: the same mission at zero latency, without a predictor."""
    return with_predictor(with_latency(spec, LatencyChoice(fixed_ms=0.0)), "none")


def compare(
    spec: MissionSpec,
    predictors: Sequence[str],
    out_dir: str | Path,
    latencies: Sequence[LatencyChoice] = (),
    run_fn: RunFn | None = None,
    *,
    jobs: int = 1,
    zero_latency: bool = False,
) -> list[dict[str, Any]]:
    """Fly the grid (up to ``jobs`` runs at once; with ``zero_latency`` also the reference run of
    :func:`zero_latency_spec`); write the tables and chart; return the comparison rows."""
    from missions.recovery import recovery_rows, write_recovery
    from missions.summary import wait_for_plots

    out = Path(out_dir)
    specs = grid(spec, predictors, latencies)
    labels = [run_label(s) for s in specs]
    all_specs = list(specs)
    zero = zero_latency_spec(spec) if zero_latency else None
    if zero is not None and run_label(zero) not in labels:
        all_specs.append(zero)
    requests = [RunRequest(s, out / run_label(s), i) for i, s in enumerate(all_specs)]
    title = f"{spec.name} ({spec.scenario}, seed {spec.seed}, {spec.duration_s:g} s, {spec.clock})"
    rows: list[dict[str, Any]] = []

    def report(summaries: list[Mapping[str, Any]]) -> None:
        rows.extend(table_rows(list(zip(specs, summaries))))
        write_table(rows, out / "comparison.csv", out / "comparison.md", title)
        recovery = None
        if zero is not None:
            runs = [(r.spec, r.out_dir, s) for r, s in zip(requests, summaries)]
            rec_rows = recovery_rows(runs, run_label(zero))
            write_recovery(rec_rows, out, f"{title}: latency recovery")
            by_label = {r["run"]: r["recovery"] for r in rec_rows}
            recovery = [by_label.get(label) for label in labels]
        wait_for_plots()  # the runs flown in this process (jobs 1): one figure at a time
        plot_comparison(rows, out / "comparison.png", title, recovery)

    # with several workers the table and chart are made while the last runs' plots are drawn
    run_requests(requests, run_fn or default_run_fn(), jobs, then=report)
    return rows


def parse_latencies(text: str | None) -> list[LatencyChoice]:
    return [] if not text else [LatencyChoice.parse(t) for t in parse_list(text)]


def check_grid(specs: Sequence[MissionSpec], source: str) -> None:
    from missions.spec import validate_spec

    for s in specs:
        validate_spec(s, f"{source} [{run_label(s)}]")


def print_grid_config(spec: MissionSpec, specs: Sequence[MissionSpec], zero_latency: bool) -> None:
    """``--print-config`` of compare / demo: the resolved mission spec and the runs of the grid, as YAML."""
    import yaml

    from missions.spec import spec_to_dict

    runs = [run_label(s) for s in specs]
    zero = run_label(zero_latency_spec(spec))
    if zero_latency and zero not in runs:
        runs.append(zero)
    print(yaml.safe_dump({"mission": spec_to_dict(spec), "runs": runs}, sort_keys=False), end="")


def _cmd(args: argparse.Namespace) -> int:
    from missions.runner import load_and_validate, options_from_args
    from pvtpp.cliutil import flat
    from pvtpp.config import ConfigError

    predictors = flat(args.predictor, required="--predictor")
    zero = not args.no_zero_latency
    try:
        spec = load_and_validate(args.spec, args.set)
        lats = parse_latencies(args.latency)
        specs = grid(spec, predictors, lats)
        check_grid(specs, args.spec)
    except (ConfigError, argparse.ArgumentTypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.print_config:
        print_grid_config(spec, specs, zero)
        return 0
    if args.out is None:
        raise ValueError("--out is required (unless --print-config)")
    run = FlyRun(dataclasses.replace(options_from_args(args), background_plots=True))
    rows = compare(spec, predictors, args.out, lats, run, jobs=args.jobs, zero_latency=zero)
    print(Path(args.out, "comparison.md").read_text())
    if zero:
        print(Path(args.out, "recovery.md").read_text())
    print_report_paths(Path(args.out), zero)
    return 1 if any(r["failure"] for r in rows) else 0


def print_report_paths(out: Path, zero_latency: bool) -> None:
    """Where the comparison's report is (the last lines compare and demo print)."""
    files = ["comparison.md", "comparison.csv", "comparison.png"] + (["recovery.md"] if zero_latency else [])
    print(f"report: {out.resolve()}/ ({', '.join(files)}; each run's summary.json in <run>/)")


def add_grid_arguments(p: argparse.ArgumentParser, latency_default: str) -> None:
    """``--predictor`` (required), ``--latency`` and ``--out``: the axes of a grid of flights and
    where they go (compare and sweep)."""
    from pvtpp.cliutil import add_list_option

    add_list_option(p, "--predictor", parse_list, "predictor ids", deprecated=["--predictors"], required=True)
    p.add_argument(
        "--latency",
        default=None,
        help=f"comma-separated latencies: 45ms (also fixed:45), profile ids, measured (default: {latency_default})",
    )
    p.add_argument("--out", default=None, help="output directory (required unless --print-config)")


def add_flight_arguments(p: argparse.ArgumentParser, all_at_once: bool = False) -> None:
    """``--jobs`` and ``--no-zero-latency`` (compare and demo). ``all_at_once``: ``--jobs``
    defaults to None, every flight at once (the demo's few)."""
    if all_at_once:
        jobs_help = (
            "flights at once, each in its own port block (default: all of them, so that no flight "
            "is left to fly alone at the end)"
        )
    else:
        jobs_help = "flights at once, each in its own port block (default: the core count, here %(default)s)"
    p.add_argument("--jobs", type=int, default=None if all_at_once else default_jobs(), help=jobs_help)
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print the resolved mission spec (--set applied) and the runs of the grid as YAML, and exit",
    )
    p.add_argument(
        "--no-zero-latency",
        action="store_true",
        help="skip the zero-latency reference flight (and the latency recovery)",
    )


def add_parser(subparsers) -> None:
    from missions.runner import add_runner_arguments

    p = subparsers.add_parser("compare", help="fly one mission per predictor (same seed) and compare them")
    p.add_argument("spec", help="mission YAML file")
    add_grid_arguments(p, "the spec's")
    add_flight_arguments(p)
    add_runner_arguments(p)
    p.set_defaults(func=_cmd)
