"""Keeping the target through a gap: the world-frame prediction through an occlusion (bounded in
time), the target's size from before the loss, the search steered onto the predicted position and
the re-detection centred and sized there (companion.target_state, .setpoint_policy, .reacquire)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.box_gate import BoxGateConfig
from companion.config import CompanionConfig
from companion.pipeline import Observation
from companion.reacquire import ReacquireConfig, Reacquirer, decision_record
from companion.safety import TrackState
from companion.setpoint_policy import SetpointPolicy
from companion.sources.base import Frame
from companion.stats import CompanionStats
from companion.target_state import TargetStateConfig, TargetTracker
from pvtpp.config import ConfigError, from_dict
from pvtpp.types import Box, TrackerOutput
from tests.companion.test_target_state import FPS, _Pipeline, _Vehicle, box_of, fly, header


def test_through_a_gap_the_target_moves_on_for_the_horizon_then_stays():
    est = fly((3.0, 0.0), seconds=1.0)  # last fix at frame 28 (every other frame)
    t_last = 28 / FPS
    near = est.predict(t_last)
    h = est.config.coast_horizon_s
    mid = est.predict_through_gap(t_last + 1.0)
    end = est.predict_through_gap(t_last + h)
    later = est.predict_through_gap(t_last + h + 5.0)
    assert est.predict(t_last + est.config.max_gap_s + 0.1) is None  # the plain one stops
    assert mid.north_m == pytest.approx(near.north_m + near.v_north_m_s * 1.0)
    assert mid.v_north_m_s == pytest.approx(near.v_north_m_s)
    assert (later.north_m, later.east_m) == pytest.approx((end.north_m, end.east_m))
    assert (later.v_north_m_s, later.v_east_m_s) == (0.0, 0.0)
    assert TargetTracker().predict_through_gap(1.0) is None


def test_the_targets_size_is_the_median_before_the_loss_and_scales_with_distance():
    est = TargetTracker(TargetStateConfig(size_fixes=40))
    vehicle = (0.0, 0.0, -20.0)
    heads = [header(i, vehicle, 0.0, -40.0, 0.0) for i in range(40)]
    for i, h in enumerate(heads):
        est.note_frame(h)
        b = box_of((23.8, 0.0), h)
        side = 24.0 if i < 30 else 48.0  # the box grows over the hidden target for the last third
        assert est.observe(i, Box.from_center((b.cx_px, b.cy_px, side * 1.5, side / 1.5)))
    d = np.hypot(23.8, 20.0)
    assert est.expected_side_px(d, 400.0) == pytest.approx(24.0, rel=0.02)
    assert est.expected_side_px(2 * d, 400.0) == pytest.approx(12.0, rel=0.02)
    drawn = est.drawn(est.predict_through_gap(heads[-1].t_capture_s), heads[-1])
    assert np.sqrt(drawn.area_px2) == pytest.approx(24.0, rel=0.05)
    assert drawn.w_px / drawn.h_px == pytest.approx(2.25)  # the last box's aspect
    assert TargetTracker().expected_side_px(10.0, 400.0) is None
    with pytest.raises(ConfigError):
        from_dict(TargetStateConfig, {"size_fixes": 0})


class _Searching(_Pipeline):
    searching = True

    def predict_at(self, t_s):
        return None  # no forecast across the gap


class _Lost:
    following = False

    def __init__(self) -> None:
        self.state = TrackState.LOST


def _lost_policy(while_searching: str):
    """The target drove east at 6 m/s and went under cover at frame 19; LOST, searching."""
    cfg = CompanionConfig()
    cfg.control.while_searching = while_searching
    heads = [header(i, (0.0, 0.0, -20.0), 0.0, -40.0, 0.0) for i in range(60)]
    veh = _Vehicle(heads[-1])
    veh.velocity = []
    veh.send_velocity = lambda sp, now_s: veh.velocity.append(sp)
    policy = SetpointPolicy(cfg, veh, _Searching(), _Lost(), CompanionStats(), lambda s: None)
    frames = [Frame(h.frame_index, h.t_capture_s, np.zeros((480, 640, 3), np.uint8), h) for h in heads]
    obs = [
        Observation(i, i / FPS, i / FPS, i / FPS, TrackerOutput(box_of((23.8, 6.0 * i / FPS), h), 1.0), True)
        for i, h in enumerate(heads[:20])
    ]
    policy.observe(frames, obs)
    policy.control(2.0, True, frames[-1])
    return policy, veh


def test_while_searching_the_vehicle_and_gimbal_are_steered_onto_the_predicted_target():
    policy, veh = _lost_policy("predicted")
    assert policy.stats.search_steers == 1 and policy.searching_steered
    assert veh.gimbal[-1].yaw_rate_rad_s > 0.1  # right: where the car is by now (east)
    v = veh.velocity[-1]
    assert v.yaw_rate_rad_s > 0.0 or v.right_m_s > 0.0  # the vehicle turns / moves towards it
    # resuming after the search keeps the limiter where the steered vehicle was (no stop)
    prev = policy.limiter.previous
    policy.resume()
    assert policy.limiter.previous == prev and not policy.searching_steered


def test_holding_while_searching_is_the_default():
    assert CompanionConfig().control.while_searching == "hold"
    policy, veh = _lost_policy("hold")
    assert policy.stats.search_steers == 0
    v = veh.velocity[-1]
    assert (v.forward_m_s, v.right_m_s, v.yaw_rate_rad_s) == (0.0, 0.0, 0.0)
    assert veh.gimbal[-1].yaw_rate_rad_s == 0.0


LAST = Box.from_center((100.0, 100.0, 48.0, 48.0))  # grown over the hidden target


def _rule(around: str, predicted: Box | None) -> Reacquirer:
    r = Reacquirer(ReacquireConfig(around=around, frames=1), BoxGateConfig())
    r.around_source = lambda frame: predicted
    r.begin(LAST, 0.0)
    return r


def test_around_predicted_centres_and_sizes_the_search_on_the_predicted_box():
    predicted = Box.from_center((300.0, 120.0, 20.0, 20.0))
    back = TrackerOutput(Box.from_center((305.0, 118.0, 20.0, 20.0)), 0.97)  # the car, back out
    near_last = TrackerOutput(Box.from_center((110.0, 100.0, 22.0, 22.0)), 0.97)  # something else
    r = _rule("predicted", predicted)
    around = r.around(None, LAST)
    assert around == predicted
    d = r.judge(5, 5 / FPS, [near_last, back], around, 1.0)
    assert d.accepted and d.candidate == back.box
    assert decision_record(d, 1)["around_xywh"] == list(predicted.to_xywh())  # logged
    # around the last box (the default) the grown box's size refuses the car (x0.42)...
    r = _rule("last", predicted)
    assert r.around(None, LAST) == LAST
    d = r.judge(5, 5 / FPS, [back], LAST, 1.0)
    assert d.state == "refused" and d.why.startswith("size")
    # ...and with no prediction the last box is used
    r = _rule("predicted", None)
    assert r.around(None, LAST) == LAST and r.size_ref is None
    assert ReacquireConfig().around == "last"
    with pytest.raises(ConfigError):
        from_dict(ReacquireConfig, {"around": "somewhere"})


def _scene() -> np.ndarray:
    """Grey road, a green car at (100, 100) and a grey-brown corner at (200, 100)."""
    img = np.full((240, 320, 3), 110, np.uint8)
    img[90:110, 90:110] = (40, 160, 50)  # BGR: green
    img[90:110, 190:210] = (90, 110, 130)  # a building corner: brownish grey
    return img


def test_a_candidate_of_another_colour_is_refused_with_min_appearance():
    from companion.appearance import colour_histogram, similarity

    img = _scene()
    car = Box.from_center((100.0, 100.0, 20.0, 20.0))
    corner = Box.from_center((200.0, 100.0, 20.0, 20.0))
    model = colour_histogram(img, car)
    assert similarity(model, colour_histogram(img, car)) == pytest.approx(1.0)
    assert similarity(model, colour_histogram(img, corner)) < 0.3
    assert colour_histogram(img, Box.from_center((500.0, 100.0, 20.0, 20.0))) is None  # outside
    frame = Frame(7, 7 / FPS, img, None)
    on_corner, on_car = TrackerOutput(corner, 0.97), TrackerOutput(car, 0.96)
    for min_appearance, expected in ((0.6, car), (0.0, corner)):
        r = Reacquirer(ReacquireConfig(frames=1, min_appearance=min_appearance), BoxGateConfig())
        r.note_template(img, car)
        r.begin(car, 0.0)
        r.note_appearance(frame, [on_corner, on_car])
        ref = Box.from_center((200.0, 100.0, 20.0, 20.0))  # the corner is nearest the reference
        d = r.judge(7, 7 / FPS, [on_corner, on_car], ref, 1.0)
        assert d.accepted and d.candidate == expected
    r = Reacquirer(ReacquireConfig(frames=1, min_appearance=0.6), BoxGateConfig())
    r.note_template(img, car)
    r.begin(car, 0.0)
    r.note_appearance(frame, [on_corner])
    d = r.judge(7, 7 / FPS, [on_corner], car, 1.0)
    assert d.state == "refused" and d.why.startswith("appearance 0.")
    r.note_appearance(Frame(8, 8 / FPS, img, None), [on_car])
    r.end()  # a search that ends forgets what it never judged
    r.begin(car, 1.0)
    assert r.judge(8, 8 / FPS, [on_car], car, 1.0).why == "appearance unknown"
    with pytest.raises(ConfigError):
        from_dict(ReacquireConfig, {"min_appearance": 1.5})
