"""`mission sweep --specs GLOB --predictor ID[,ID] --latency ... --out DIR [--workers N] [--address RAY]
[--set KEY=VALUE] [--companion-set A.B=C]`.

The grid (every mission file matching GLOB x every predictor x every latency) runs in parallel:
on Ray when it is installed (the optional ``ray`` extra; a local Ray by default, ``--address``
joins a cluster), otherwise in local worker processes. Every run gets its own block of MAVLink
ports and its own zenoh port, so runs on one machine never collide. All summaries end up in one
table: ``DIR/sweep.csv``, ``DIR/sweep.md`` (and each run's own files under
``DIR/<mission>/<predictor>@<latency>/``). ``--set`` overrides a field of every mission file and
``--companion-set`` a companion config key of every run, as in ``mission run``.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import importlib
import logging
import sys
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from missions.compare import add_grid_arguments, grid, run_label, table_rows, write_table
from missions.spec import LatencyChoice, MissionSpec

__all__ = ["SweepJob", "add_parser", "build_jobs", "plot_sweep", "run_job", "sweep"]

log = logging.getLogger(__name__)

PORTS_PER_RUN = 10


@dataclass(frozen=True)
class SweepJob:
    spec: MissionSpec
    out_dir: str
    index: int
    mavlink_base: int
    zenoh_port: int
    #: "module:function" taking the job and returning a summary; default flies the real processes
    run_fn: str = "missions.sweep:fly_job"
    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)


def fly_job(job: SweepJob) -> dict[str, Any]:
    from missions.launch import RunnerOptions, RunnerPorts
    from missions.runner import run_mission

    ports = RunnerPorts.block(job.mavlink_base, job.zenoh_port)
    return run_mission(job.spec, job.out_dir, RunnerOptions(ports=ports, **dict(job.options))).summary


def run_job(job: SweepJob) -> dict[str, Any]:
    """Worker entry point (a local process or a Ray task)."""
    module, _, attr = job.run_fn.partition(":")
    fn = getattr(importlib.import_module(module), attr)
    return dict(fn(job))


def build_jobs(
    specs: Sequence[MissionSpec],
    predictors: Sequence[str],
    latencies: Sequence[LatencyChoice],
    out_dir: Path,
    mavlink_base: int,
    zenoh_base: int,
    run_fn: str = "missions.sweep:fly_job",
    options: Mapping[str, Any] | None = None,
) -> list[SweepJob]:
    jobs = []
    for spec in specs:
        for s in grid(spec, predictors, latencies):
            i = len(jobs)
            jobs.append(
                SweepJob(
                    s,
                    str(out_dir / spec.name / run_label(s)),
                    i,
                    mavlink_base + PORTS_PER_RUN * i,
                    zenoh_base + i,
                    run_fn,
                    dict(options or {}),
                )
            )
    names = [j.spec.name for j in jobs]
    if len({(j.spec.name, run_label(j.spec)) for j in jobs}) != len(jobs):
        raise ValueError(f"two missions share a name, their outputs would collide: {sorted(names)}")
    return jobs


def _ray():
    try:
        import ray
    except ImportError:
        return None
    return ray


def _run_local(jobs: Sequence[SweepJob], workers: int) -> list[dict[str, Any]]:
    import multiprocessing

    from tqdm import tqdm

    results: list[dict[str, Any] | None] = [None] * len(jobs)
    ctx = multiprocessing.get_context("spawn")  # no fork: the parent may hold zenoh / socket threads
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futs = {pool.submit(run_job, j): j.index for j in jobs}
        for fut in tqdm(as_completed(futs), total=len(futs), desc="sweep", unit="run"):
            i = futs[fut]
            try:
                results[i] = fut.result()
            except Exception as exc:  # a worker that died is recorded as a failed run, not lost
                log.error("run %s failed: %s", jobs[i].out_dir, exc)
                results[i] = {"failure": {"kind": "worker-error", "message": f"{type(exc).__name__}: {exc}"}}
    return [r or {} for r in results]


def _run_ray(ray, jobs: Sequence[SweepJob], workers: int, address: str | None) -> list[dict[str, Any]]:
    if not ray.is_initialized():
        ray.init(address=address, num_cpus=None if address else workers, log_to_driver=False)
    task = ray.remote(run_job)
    refs = [task.remote(j) for j in jobs]
    out = []
    for j, ref in zip(jobs, refs):
        try:
            out.append(ray.get(ref))
        except Exception as exc:  # ray wraps worker errors in its own types
            log.error("run %s failed: %s", j.out_dir, exc)
            out.append({"failure": {"kind": "worker-error", "message": f"{type(exc).__name__}: {exc}"}})
    return out


def sweep(
    specs: Sequence[MissionSpec],
    predictors: Sequence[str],
    latencies: Sequence[LatencyChoice],
    out_dir: str | Path,
    *,
    workers: int = 1,
    backend: str = "auto",
    address: str | None = None,
    mavlink_base: int = 15000,
    zenoh_base: int = 17000,
    run_fn: str = "missions.sweep:fly_job",
    options: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Run the grid and write the combined table; returns its rows (grid order)."""
    out = Path(out_dir)
    jobs = build_jobs(specs, predictors, latencies, out, mavlink_base, zenoh_base, run_fn, options)
    ray = _ray() if backend in ("auto", "ray") else None
    if backend == "ray" and ray is None:
        raise RuntimeError("backend 'ray' asked for, but ray is not installed (pip install '.[ray]')")
    if ray is not None:
        log.info("sweep: %d runs on Ray (%s)", len(jobs), address or "local")
        summaries = _run_ray(ray, jobs, workers, address)
    else:
        log.info("sweep: %d runs in %d local worker processes", len(jobs), workers)
        summaries = _run_local(jobs, workers)
    rows = table_rows([(j.spec, s) for j, s in zip(jobs, summaries)])
    write_table(rows, out / "sweep.csv", out / "sweep.md", f"sweep: {len(jobs)} runs")
    plot_sweep(rows, out / "sweep.png", f"sweep: {len(jobs)} runs")
    return rows


#: the metrics drawn per mission: (summary key, axis label)
SWEEP_METRICS = (("cle_mean_px", "mean CLE (px, lower is better)"), ("dp20", "DP@20 px"))


def plot_sweep(rows: Sequence[Mapping[str, Any]], path: Path, title: str) -> Path:
    """The grid as lines: per mission a row of panels (mean CLE, DP@20) against latency, one line
    per predictor (its own colour and line style); every axis from 0; failed runs are gaps."""
    from pvtpp.bench.plots import pyplot, save, series_styles

    plt = pyplot()
    missions = list(dict.fromkeys(r["mission"] for r in rows))
    predictors = list(dict.fromkeys(r["predictor"] for r in rows))
    latencies = list(dict.fromkeys(r["latency"] for r in rows))
    styles = dict(zip(predictors, series_styles(len(predictors))))
    fig, axes = plt.subplots(
        len(missions),
        len(SWEEP_METRICS),
        figsize=(5 * len(SWEEP_METRICS), 2.8 * len(missions) + 0.6),
        squeeze=False,
    )
    for axrow, mission in zip(axes, missions):
        for ax, (key, label) in zip(axrow, SWEEP_METRICS):
            for p in predictors:
                by_lat = {
                    r["latency"]: r[key] for r in rows if r["mission"] == mission and r["predictor"] == p
                }
                ys = [float("nan") if by_lat.get(lat) is None else by_lat[lat] for lat in latencies]
                ax.plot(range(len(latencies)), ys, marker="o", label=p, **styles[p])
            ax.set_xticks(range(len(latencies)))
            ax.set_xticklabels(latencies, fontsize=7, rotation=15)
            ax.set_ylim(bottom=0.0)
            ax.set_title(f"{mission}: {label}", fontsize=9)
            ax.set_xlabel("latency", fontsize=8)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, title="predictor", title_fontsize=7)
    fig.suptitle(title, fontsize=10)
    return save(fig, path)


def print_sweep_config(
    specs: Sequence[MissionSpec], predictors: Sequence[str], latencies: Sequence[LatencyChoice]
) -> None:
    """``--print-config``: every resolved mission spec and the runs of the grid, as YAML."""
    import yaml

    from missions.spec import spec_to_dict

    runs = [f"{s.name}/{run_label(g)}" for s in specs for g in grid(s, predictors, latencies)]
    doc = {"missions": [spec_to_dict(s) for s in specs], "runs": runs}
    print(yaml.safe_dump(doc, sort_keys=False), end="")


def _cmd(args: argparse.Namespace) -> int:
    from missions.compare import check_grid, parse_latencies
    from missions.spec import load_spec, validate_spec
    from pvtpp.cliutil import flat
    from pvtpp.config import ConfigError

    paths = sorted(glob.glob(args.specs, recursive=True))
    if not paths:
        print(f"error: no mission files match {args.specs!r}", file=sys.stderr)
        return 2
    predictors = flat(args.predictor, required="--predictor")
    options = {"extra_companion_args": tuple(a for kv in args.companion_set for a in ("--set", kv))}
    try:
        specs = [validate_spec(load_spec(p, args.set), p) for p in paths]
        lats = parse_latencies(args.latency)
        for p, s in zip(paths, specs):
            check_grid(grid(s, predictors, lats), p)
        if args.print_config:
            print_sweep_config(specs, predictors, lats)
            return 0
        if args.out is None:
            raise ValueError("--out is required (unless --print-config)")
        rows = sweep(
            specs,
            predictors,
            lats,
            args.out,
            workers=args.workers,
            backend=args.backend,
            address=args.address,
            mavlink_base=args.port_base,
            zenoh_base=args.zenoh_port_base,
            options=options,
        )
    except (ConfigError, ValueError, RuntimeError, argparse.ArgumentTypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(Path(args.out, "sweep.md").read_text())
    print(
        f"report: {Path(args.out).resolve()}/ (sweep.md, sweep.csv, sweep.png; each run in <mission>/<run>/)"
    )
    return 1 if any(r["failure"] for r in rows) else 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("sweep", help="fly a grid of missions x predictors x latencies in parallel")
    p.add_argument("--specs", required=True, help="glob of mission YAML files (quote it)")
    add_grid_arguments(p, "each spec's own")
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print every resolved mission spec (--set applied) and the runs of the grid as YAML, and exit",
    )
    p.add_argument("--workers", type=int, default=1, help="parallel runs (each uses ~2 processes)")
    p.add_argument(
        "--backend", choices=["auto", "ray", "local"], default="auto", help="auto: Ray if installed"
    )
    p.add_argument("--address", default=None, help="Ray cluster address; unset: a local Ray")
    p.add_argument("--port-base", type=int, default=15000, help="first MAVLink port (10 per run)")
    p.add_argument("--zenoh-port-base", type=int, default=17000, help="first zenoh port (1 per run)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a field of every mission file",
    )
    p.add_argument(
        "--companion-set",
        action="append",
        default=[],
        metavar="A.B=C",
        help="override a companion config key in every run (passed to `companion run --set`)",
    )
    p.set_defaults(func=_cmd)
