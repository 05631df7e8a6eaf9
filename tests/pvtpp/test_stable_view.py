"""pvtpp.stable_view: the stabilised pixel frame and its continuous form along a track."""

from __future__ import annotations

import math

import pytest

from pvtpp.stable_view import StableView

FX = 320.0


def _view() -> StableView:
    return StableView(FX, FX, 320.0, 240.0, az0_rad=0.3, el0_rad=math.radians(-30.0))


def test_to_px_wraps_at_half_a_turn_and_the_continuous_form_does_not():
    s_az = FX * math.cos(math.radians(-30.0))
    el = math.radians(-30.0)
    wrapped, cont = _view(), _view()
    prev = None
    for k in range(0, 50):  # the target's azimuth 0 .. 1.4 turns past the reference, 0.18 rad a step
        az = 0.3 + 0.18 * k
        u_w, v_w = wrapped.to_px(az, el)
        u_c, v_c = cont.to_px_continuous(az, el)
        assert v_w == v_c == pytest.approx(240.0)
        if 0.18 * k < math.pi:  # within half a turn: the same numbers, bit for bit
            assert u_c == u_w
        else:
            assert u_w == pytest.approx(u_c - 2 * math.pi * s_az)
        if prev is not None:
            assert u_c - prev == pytest.approx(0.18 * s_az)
        prev = u_c
        # both map back to the same direction (azimuth is periodic)
        a_w, _ = wrapped.to_angles(u_w, v_w)
        a_c, _ = cont.to_angles(u_c, v_c)
        assert math.cos(a_w - a_c) == pytest.approx(1.0)


def test_the_continuous_form_follows_the_target_back_and_both_ways():
    v = _view()
    el = math.radians(-30.0)
    path = [
        0.3 + d for d in (0.0, 2.0, 3.0, 3.5, 3.0, 2.0, -1.0, -3.0, -3.5)
    ]  # out past pi, back, and past -pi
    us = [v.to_px_continuous(az, el)[0] for az in path]
    s_az = v.s_az_px
    assert [(u - 320.0) / s_az for u in us] == pytest.approx([a - 0.3 for a in path])
