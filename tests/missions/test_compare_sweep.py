import csv
import itertools

import pytest

from missions.compare import RunRequest, compare, grid
from missions.spec import LatencyChoice, MissionSpec, PredictorSpec, TrackerSpec
from missions.sweep import SweepJob, build_jobs, sweep

# how much each fake predictor compensates, and how latency hurts: a deterministic toy model
_GAIN = {"none": 0.0, "kf": 0.5, "pvtpp-m": 0.8}


def _spec(name="m", seed=3):
    return MissionSpec(
        name=name,
        duration_s=5.0,
        scenario="follow-car-v0",
        tracker=TrackerSpec("t"),
        seed=seed,
        latency=LatencyChoice(fixed_ms=45.0),
        predictor=PredictorSpec("none"),
    )


def _toy_summary(spec):
    lat = spec.latency_spec.fixed_ms
    cle = 2.0 + 0.4 * lat * (1.0 - _GAIN[spec.predictor.name]) + spec.seed * 0.01
    return {
        "cle_mean_px": cle,
        "cle_median_px": cle * 0.9,
        "dp20": max(0.0, 1.0 - cle / 40.0),
        "auc": max(0.0, 0.8 - cle / 100.0),
        "target_in_view_ratio": 1.0,
        "lost_events": 0,
        "follow_distance_rmse_m": 1.5,
        "latency_ms": {"median": lat, "p90": lat},
        "failure": None,
    }


def fake_job(job: SweepJob):
    """Runs in a worker process (imported by name)."""
    if job.spec.predictor.name == "boom":
        raise RuntimeError("simulated worker crash")
    return _toy_summary(job.spec)


def test_grid_varies_only_predictor_and_latency():
    specs = grid(_spec(), ["none", "pvtpp-m"], [LatencyChoice(fixed_ms=45), LatencyChoice(fixed_ms=90)])
    assert [(s.predictor.name, s.latency_spec.fixed_ms) for s in specs] == [
        ("none", 45),
        ("pvtpp-m", 45),
        ("none", 90),
        ("pvtpp-m", 90),
    ]
    assert {s.seed for s in specs} == {3} and {s.scenario for s in specs} == {"follow-car-v0"}


def test_compare_writes_table_and_chart(tmp_path):
    seen = []

    def run(req: RunRequest):
        seen.append(req.out_dir.name)
        return _toy_summary(req.spec)

    rows = compare(_spec(), ["none", "kf", "pvtpp-m"], tmp_path, run_fn=run)
    assert seen == ["none@45ms", "kf@45ms", "pvtpp-m@45ms"]
    assert [r["predictor"] for r in rows] == ["none", "kf", "pvtpp-m"]
    cles = [r["cle_mean_px"] for r in rows]
    assert cles == sorted(cles, reverse=True)
    with open(tmp_path / "comparison.csv") as f:
        table = list(csv.DictReader(f))
    assert [t["predictor"] for t in table] == ["none", "kf", "pvtpp-m"]
    assert float(table[0]["cle_mean_px"]) == pytest.approx(cles[0])
    md = (tmp_path / "comparison.md").read_text()
    assert "| pvtpp-m | 45ms |" in md.replace("| m | follow-car-v0 | 3 ", "")
    assert (tmp_path / "comparison.png").stat().st_size > 2000


def test_sweep_local_processes_collects_every_run(tmp_path):
    specs = [_spec("a", 1), _spec("b", 2)]
    lats = [LatencyChoice(fixed_ms=45), LatencyChoice(fixed_ms=90)]
    rows = sweep(
        specs,
        ["none", "pvtpp-m", "boom"],
        lats,
        tmp_path,
        workers=2,
        backend="local",
        run_fn="tests.missions.test_compare_sweep:fake_job",
    )
    assert len(rows) == 12
    by = {(r["mission"], r["predictor"], r["latency"]): r for r in rows}
    assert by[("b", "pvtpp-m", "90ms")]["cle_mean_px"] == pytest.approx(
        _toy_summary(grid(specs[1], ["pvtpp-m"], [lats[1]])[0])["cle_mean_px"]
    )
    assert by[("a", "boom", "45ms")]["failure"] == "worker-error"
    assert by[("a", "none", "45ms")]["failure"] == ""
    with open(tmp_path / "sweep.csv") as f:
        assert len(list(csv.DictReader(f))) == 12


def test_sweep_jobs_get_distinct_ports_and_dirs(tmp_path):
    jobs = build_jobs([_spec("a"), _spec("b")], ["none", "kf"], [], tmp_path, 14850, 17680)
    assert len({j.mavlink_base for j in jobs}) == 4 and len({j.zenoh_port for j in jobs}) == 4
    assert all(b.mavlink_base - a.mavlink_base >= 3 for a, b in itertools.pairwise(jobs))
    assert len({j.out_dir for j in jobs}) == 4
    with pytest.raises(ValueError, match="share a name"):
        build_jobs([_spec("a"), _spec("a")], ["none"], [], tmp_path, 14850, 17680)


def test_sweep_refuses_ray_when_missing(tmp_path):
    try:
        import ray  # noqa: F401
    except ImportError:
        with pytest.raises(RuntimeError, match="ray is not installed"):
            sweep(
                [_spec()],
                ["none"],
                [],
                tmp_path,
                backend="ray",
                run_fn="tests.missions.test_compare_sweep:fake_job",
            )
    else:
        rows = sweep(
            [_spec()],
            ["none"],
            [],
            tmp_path,
            backend="ray",
            run_fn="tests.missions.test_compare_sweep:fake_job",
        )
        assert rows[0]["cle_mean_px"] == pytest.approx(_toy_summary(_spec())["cle_mean_px"])


def test_sweep_cli_applies_set_and_companion_set_to_every_run(tmp_path, monkeypatch, capsys):
    import missions.sweep as sw
    from missions.cli import main

    seen = {}

    def fake_sweep(specs, predictors, latencies, out_dir, **kw):
        jobs = build_jobs(specs, predictors, latencies, tmp_path, 15000, 17000, options=kw["options"])
        seen.update(jobs=jobs)
        (tmp_path / "sweep.md").write_text("table\n")
        return [{"failure": ""} for _ in jobs]

    monkeypatch.setattr(sw, "sweep", fake_sweep)
    rc = main(
        [
            "sweep", "--specs", "missions/library/follow-car.yaml", "--predictor", "none,kf", "--predictor", "pvtpp-m",
            "--latency", "45ms,fixed:90", "--set", "duration_s=8", "--companion-set", "control.gimbal.kff=0",
            "--out", str(tmp_path),
        ]
    )  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    jobs = seen["jobs"]
    assert [(j.spec.predictor.name, j.spec.latency_spec.fixed_ms) for j in jobs] == [
        ("none", 45.0), ("kf", 45.0), ("pvtpp-m", 45.0), ("none", 90.0), ("kf", 90.0), ("pvtpp-m", 90.0),
    ]  # fmt: skip
    assert {j.spec.duration_s for j in jobs} == {8.0}
    assert {tuple(j.options["extra_companion_args"]) for j in jobs} == {("--set", "control.gimbal.kff=0")}
    assert "sweep.md" in capsys.readouterr().out
    assert main(["sweep", "--specs", "missions/library/follow-car.yaml", "--predictor", "none",
                 "--set", "duration_z=8", "--out", str(tmp_path)]) == 2  # fmt: skip


def test_sweep_help_shows_the_defaults(capsys):
    from missions.cli import main

    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    assert "(default: 1)" in " ".join(capsys.readouterr().out.split())
