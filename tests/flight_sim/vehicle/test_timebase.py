import pytest

from flight_sim.timebase import Rates, RatesError, Timebase, choose_rates


def test_grid_is_exact_integer_ns():
    tb = Timebase(Rates(physics_hz=300, control_hz=50, camera_fps=30))
    assert (tb.steps_per_tick, tb.steps_per_frame) == (6, 10)
    assert tb.t_ns(300 * 3600 * 10) == 36_000 * 10**9  # ten hours, no drift
    assert tb.t_ns(1) == 3_333_333 and tb.t_ns(3) == 10_000_000
    assert [tb.is_frame_step(s) for s in (0, 5, 10)] == [True, False, True]
    assert tb.steps_for_interval_us(100_000) == 30 and tb.steps_for_interval_us(1) == 1


@pytest.mark.parametrize(
    ("rates", "message"),
    [
        (Rates(physics_hz=100), "below the minimum"),
        (Rates(physics_hz=240, control_hz=50), "control_hz=50 does not divide physics_hz=240"),
        (Rates(physics_hz=300, camera_fps=40), "camera_fps=40 does not divide"),
        (Rates(physics_hz=300, control_hz=0), "positive integer"),
        (Rates(physics_hz=300.0), "positive integer"),  # type: ignore[arg-type]
    ],
)
def test_inconsistent_rates_are_refused(rates, message):
    with pytest.raises(RatesError, match=message):
        Timebase(rates)


def test_choose_rates_finds_a_common_grid():
    assert choose_rates(30).physics_hz == 300
    assert choose_rates(24).physics_hz == 600
    assert choose_rates(25, control_hz=40).physics_hz == 400
    with pytest.raises(RatesError):
        choose_rates(30, physics_hz=320)


def test_participant_specs_and_ownership():
    from flight_sim.lockstep import Participant, parse_participant

    assert parse_participant("companion") == Participant("companion")
    assert parse_participant("mission=255:190") == Participant("mission", 255, 190)
    assert parse_participant("gcs=7") == Participant("gcs", 7, None)
    for bad in ("", "a/b=1", "x=0", "x=1:999", "x=one"):
        with pytest.raises(ValueError):
            parse_participant(bad)
    bare = Participant("companion")
    assert bare.owns((1, 191)) and bare.owns((2, 1)) and not bare.owns((1, 1)) and not bare.owns((1, 154))
    assert Participant("m", 255, 190).owns((255, 190)) and not Participant("m", 255, 190).owns((255, 1))
