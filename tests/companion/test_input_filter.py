"""tracking.input_filter: a learned predictor fed the kf filter's boxes instead of the tracker's."""

from __future__ import annotations

import numpy as np
import pytest

import pvtpp
from companion.config import CompanionConfig
from companion.factory import flight_predictor
from companion.input_filter import FilteredInput, with_input_filter
from pvtpp.config import from_dict, load_config
from pvtpp.types import Box, PredictionSource, TrackResult

V = (4.0, -1.5)  # px per frame
STRIDE = 2


def _track(noise_px: float, n: int = 40, seed: int = 3):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(1, n + 1):
        f = STRIDE * k
        cx, cy = 200.0 + V[0] * f, 300.0 + V[1] * f
        dx, dy = rng.normal(0.0, noise_px, 2)
        t = (f + STRIDE) / 30.0
        out.append((f, (cx, cy), TrackResult(f, Box.from_center((cx + dx, cy + dy, 40.0, 30.0)), 1.0, t, t)))
    return out


def test_the_learned_predictor_sees_the_filtered_boxes_nearer_the_truth():
    """Fed a noisy constant-velocity track, P_M behind the filter is given boxes nearer the true
    centre than the tracker's, and its forecasts start from them."""
    raw, filt = pvtpp.load_predictor("pvtpp-m"), FilteredInput(pvtpp.load_predictor("pvtpp-m"))
    seen = []
    inner_update = filt.inner.update
    filt.inner.update = lambda r, features=None: (seen.append(r), inner_update(r, features))[1]
    init = Box.from_center((200.0, 300.0, 40.0, 30.0))
    raw.reset(init, 0)
    filt.reset(init, 0)
    track = _track(3.0)
    err_raw, err_filt, fc_raw, fc_filt = [], [], [], []
    for i, (f, truth, res) in enumerate(track):
        raw.update(res)
        filt.update(res)
        if i >= 10:
            err_raw.append(np.hypot(res.box.cx_px - truth[0], res.box.cy_px - truth[1]))
            got = seen[-1].box
            err_filt.append(np.hypot(got.cx_px - truth[0], got.cy_px - truth[1]))
            nxt = (200.0 + V[0] * (f + 3), 300.0 + V[1] * (f + 3))
            for p, acc in ((raw, fc_raw), (filt, fc_filt)):
                b = p.predict([f + 3.0])[0]
                assert b.source == PredictionSource.PREDICTOR
                acc.append(np.hypot(b.box.cx_px - nxt[0], b.box.cy_px - nxt[1]))
    assert [r.frame_index for r in seen] == [f for f, _, _ in track]
    assert all(r.unclipped_box is None for r in seen)
    assert np.mean(err_filt) < 0.9 * np.mean(err_raw)  # 3.27 against 3.97 px here
    assert np.mean(fc_filt) < np.mean(fc_raw)


def test_only_forecasters_with_a_horizon_are_wrapped_and_the_config_is_checked():
    m = pvtpp.load_predictor("pvtpp-m")
    assert isinstance(with_input_filter(m, "kf"), FilteredInput)
    assert with_input_filter(m, "off") is m
    for name in ("kf", "none"):
        p = pvtpp.load_predictor(name)
        assert with_input_filter(p, "kf") is p
    with pytest.raises(ValueError, match="input_filter"):
        with_input_filter(m, "median")
    assert CompanionConfig().tracking.input_filter == "kf"  # the companion's default
    assert from_dict(CompanionConfig, {"tracking": {"input_filter": "off"}}).tracking.input_filter == "off"
    # `--set tracking.input_filter=off` as a user writes it (YAML reads the word as False)
    t = load_config(CompanionConfig, None, ["tracking.input_filter=off", "tracking.search_hint=off"]).tracking
    assert (t.input_filter, t.search_hint) == ("off", "off")
    with pytest.raises(Exception, match="input_filter"):
        from_dict(CompanionConfig, {"tracking": {"input_filter": "median"}})


def _chain(predictor) -> list[str]:
    names = []
    while predictor is not None:
        names.append(type(predictor).__name__)
        predictor = getattr(predictor, "inner", None)
    return names


def test_a_flight_gives_p_m_the_filtered_boxes_by_default_and_off_restores_the_papers_input():
    default = from_dict(CompanionConfig, {"tracking": {"predictor": "pvtpp-m"}})
    chain = _chain(flight_predictor(default))
    assert "FilteredInput" in chain and chain.index("FilteredInput") == len(chain) - 2  # next to P_M
    off = from_dict(CompanionConfig, {"tracking": {"predictor": "pvtpp-m", "input_filter": "off"}})
    assert "FilteredInput" not in _chain(flight_predictor(off))
    # the KF and none are never filtered
    for name in ("kf", "none"):
        cfg = from_dict(CompanionConfig, {"tracking": {"predictor": name}})
        assert "FilteredInput" not in _chain(flight_predictor(cfg))
