import numpy as np
import pytest

from pvtpp.bench.latency import (
    LatencyProfile,
    LatencySpec,
    load_profile,
    profile_from_runtime,
    resolve_profile,
    save_profile,
)
from pvtpp.config import ConfigError
from pvtpp.registries import LATENCY_PROFILES


def test_builtin_xavier_profiles_match_paper_figures():
    means = {}
    for pid, ms in (("xavier-siamrpn-mobile", 45), ("xavier-siammask", 71), ("xavier-siamrpn-r50", 166)):
        prof = resolve_profile(pid)
        s = prof.sampler(seed=1)
        draws = np.array([s.track_s() for _ in range(2000)])
        means[pid] = draws.mean()
        assert abs(draws.mean() - ms / 1000) < 0.002
        assert s.predictor_s() == pytest.approx(0.005)
    assert means["xavier-siamrpn-mobile"] < means["xavier-siammask"] < means["xavier-siamrpn-r50"]
    assert "xavier-siamrpn-mobile-v1" in LATENCY_PROFILES.ids()


def test_sampler_is_seeded():
    prof = resolve_profile("xavier-siammask")
    a = [prof.sampler(7).track_s() for _ in range(3)]
    s1, s2, s3 = prof.sampler(7), prof.sampler(7), prof.sampler(8)
    assert [s1.track_s() for _ in range(5)] == [s2.track_s() for _ in range(5)]
    assert s3.track_s() != a[0]


def test_trace_replays_in_order_and_cycles():
    prof = profile_from_runtime([0.1, 0.02, 0.03])
    s = prof.sampler()
    assert s.init_s() == pytest.approx(0.1)
    assert [s.track_s() for _ in range(5)] == pytest.approx([0.02, 0.03, 0.02, 0.03, 0.02])


def test_yaml_round_trip_and_unknown_key(tmp_path):
    prof = LatencyProfile(
        id="jetson-test",
        platform="jetson",
        model="m",
        track=LatencySpec(kind="lognormal", mean_ms=40, std_ms=4, min_ms=10),
        predictor=LatencySpec.fixed(3),
    )
    path = save_profile(prof, tmp_path / "p.yaml")
    back = load_profile(path)
    assert back == prof
    path.write_text("track: {kind: fixed, ms: 5, jitter: 1}\n")
    with pytest.raises(ConfigError, match="track.jitter"):
        load_profile(path)
    path.write_text("track: {kind: gaussian}\n")
    with pytest.raises(ConfigError, match="track.kind"):
        load_profile(path)


def test_fixed_shorthand_and_bad_specs():
    from pvtpp.bench.latency import parse_fixed_ms

    assert resolve_profile("fixed:12").sampler().track_s() == pytest.approx(0.012)
    # one syntax, two spellings: 45ms (documented) and fixed:45
    assert resolve_profile("12ms").sampler().track_s() == pytest.approx(0.012)
    assert parse_fixed_ms("45ms") == parse_fixed_ms("fixed:45") == 45.0
    assert parse_fixed_ms("12.5ms") == 12.5
    # profile ids (even ones ending in "ms"), files and traces are not fixed latencies
    assert parse_fixed_ms("fixed-10ms-v1") is None and parse_fixed_ms("fixed-10ms") is None
    assert parse_fixed_ms("xavier-siamrpn-mobile") is None and parse_fixed_ms("trace:a.pkl") is None
    with pytest.raises(ValueError, match="fixed:<milliseconds>"):
        parse_fixed_ms("fixed:soon")
    with pytest.raises(ValueError, match="trace_ms"):
        LatencySpec.trace([1.0, float("nan")])
    with pytest.raises(ValueError):
        LatencySpec.fixed(-1)


def test_trace_from_an_official_raw_pickle(tmp_path):
    import pickle

    p = tmp_path / "t" / "v.pkl"
    p.parent.mkdir()
    obj = {
        "results_raw": [[1, 2, 3, 4]] * 3,
        "timestamps": [0.05, 0.12, 0.2],
        "input_fidx": [0, 2, 4],
        "runtime": [0.05, 0.06, 0.07],
    }
    p.write_bytes(pickle.dumps(obj))
    s = resolve_profile(f"trace:{p}").sampler()
    assert s.init_s() == pytest.approx(0.05)
    assert [s.track_s() for _ in range(3)] == pytest.approx([0.06, 0.07, 0.06])
