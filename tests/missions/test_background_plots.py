"""A run's plots drawn in the background (``RunnerOptions.background_plots``): summary.json is
there when ``summarize_run`` returns, the plots once ``wait_for_plots`` has returned; compare's
report step (``run_requests(..., then=...)``) gets every run's summary, also from worker processes."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from missions import summary as summary_mod
from missions.compare import RunRequest, run_requests
from missions.flight import FlightState
from missions.summary import summarize_run, wait_for_plots
from tests.missions.test_parallel_recovery import _spec
from tests.missions.test_report import _truth
from tests.missions.test_wrong_object import _run_dir


def test_summary_first_plots_after(tmp_path) -> None:
    truth = _truth(30)
    run = _run_dir(tmp_path, truth)
    state = FlightState(acquisition_frame=0, acquisition_box=truth[0].box)
    with summary_mod._PLOT_LOCK:  # hold the plotter back: the summary must not wait for it
        s = summarize_run(_spec(), run, state, None, background_plots=True)
        assert (run / "summary.json").is_file() and s["wrong_object"]["frames"] == 4
        assert not (run / "cle.png").exists() and not (run / "trajectory.png").exists()
    assert wait_for_plots(timeout_s=120)
    assert (run / "cle.png").stat().st_size > 0 and (run / "trajectory.png").stat().st_size > 0
    assert wait_for_plots()  # nothing left


def fake_run(req: RunRequest) -> Mapping[str, Any]:  # module level: pickles to a worker process
    return {"index": req.index, "failure": None}


def test_then_gets_all_summaries_in_order(tmp_path) -> None:
    reqs = [RunRequest(_spec(), tmp_path / f"r{i}", i) for i in range(3)]
    for jobs in (1, 2):
        seen: list[list[Mapping[str, Any]]] = []
        out = run_requests(reqs, fake_run, jobs, then=seen.append)
        assert [s["index"] for s in out] == [0, 1, 2]
        assert seen == [out]
