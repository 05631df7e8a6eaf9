"""The latest-frame rule shared by the bench runner and the companion pipeline."""

from pvtpp.schedule import FrameGrid, pick_newest


def test_the_tracker_takes_the_newest_frame_captured_when_it_is_free():
    times = [1.0, 2.0, 3.0, 4.0]
    p = pick_newest(times, 3.5)
    assert (p.index, p.t_start, p.skipped) == (2, 3.5, 2)  # frames at 1 and 2 s are skipped
    # free before any frame: it starts with the first one, nothing skipped
    p = pick_newest(times, 0.5)
    assert (p.index, p.t_start, p.skipped) == (0, 1.0, 0)


def test_nothing_to_pick_before_now_after_the_end_or_without_frames():
    assert pick_newest([], 1.0) is None
    assert pick_newest([2.0], 1.0, now=1.5) is None  # it would start at 2 s: not yet
    assert pick_newest([2.0], 1.0, now=2.0).t_start == 2.0
    assert pick_newest([2.0], 3.0, end=3.0) is None  # nothing is shown any more
    # a capture within the tolerance of the start counts as captured by then
    assert pick_newest([1.0, 2.0 + 1e-13], 2.0, tolerance=1e-12).index == 1
    assert pick_newest([1.0, 2.0 + 1e-13], 2.0).index == 0


def test_frame_grid_is_exact_in_integer_ns():
    g = FrameGrid(30.0)
    assert [g.frame_time_ns(f) for f in range(4)] == [0, 33_333_334, 66_666_667, 100_000_000]
    assert g.newest_frame(33_333_333) == 0 and g.newest_frame(33_333_334) == 1
    assert list(g.times_ns(2, 4)) == [66_666_667, 100_000_000] and len(g.times_ns(5, 3)) == 0
    # picking on the grid: free at 70 ms, frames 1..9 pending -> frame 2
    p = pick_newest(g.times_ns(1, 10), 70_000_000)
    assert 1 + p.index == 2 and p.t_start == 70_000_000


def test_one_forecast_horizon_for_the_bench_and_the_flight():
    from pvtpp.schedule import forecast_horizon, forecast_targets

    # through the frame shown when the next result arrives (+1 for the current one), at least 3
    assert forecast_horizon(1.35) == 4 and forecast_horizon(4.98) == 7 and forecast_horizon(2.0) == 4
    assert forecast_horizon(0.0) == 3 and forecast_horizon(float("nan")) == 3
    assert forecast_horizon(4.98, max_frames=5) == 5
    # from the frame shown when the forecasts are ready, never the processed frame
    assert forecast_targets(10, 12, 1.35) == [12, 13, 14, 15]
    assert forecast_targets(10, 10, 0.2) == [11, 12, 13]
    assert forecast_targets(10, 12, 1.35, last_frame=13) == [12, 13]
