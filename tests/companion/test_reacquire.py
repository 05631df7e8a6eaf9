"""Re-acquisition after LOST (companion.reacquire): the rule on scripted candidates, the pipeline's
re-detection mode, and a companion on loopback MAVLink whose target hides and comes back."""

from __future__ import annotations

import json

import numpy as np
import pytest

from companion.box_gate import BoxGateConfig
from companion.config import CompanionConfig
from companion.reacquire import REACQUIRE_RECORD, REACQUIRED_REASON, ReacquireConfig, Reacquirer
from pvtpp.config import ConfigError, from_dict
from pvtpp.types import Box, TrackerOutput
from tests.companion.doubles import BlobTracker
from tests.companion.harness import make_rig

LAST = Box.from_center((100.0, 100.0, 20.0, 20.0))


def cand(cx: float, cy: float, score: float = 0.97, side: float = 20.0) -> TrackerOutput:
    return TrackerOutput(Box.from_center((cx, cy, side, side)), score)


def rule(**kw) -> Reacquirer:
    r = Reacquirer(ReacquireConfig(**kw), BoxGateConfig())
    r.begin(LAST, 0.0)
    return r


def judge(r: Reacquirer, k: int, cands: list[TrackerOutput]):
    return r.judge(k, k / 30.0, cands, LAST, 1.0)


def test_three_consistent_candidates_re_acquire_and_not_before():
    r = rule(frames=3)
    states = [judge(r, k, [cand(110 + 2 * k, 100)]).state for k in range(3)]
    assert states == ["pending", "pending", "accepted"]
    d = r.take_decisions()
    assert [x.streak for x in d] == [1, 2, 3] and d[-1].candidate == cand(114, 100).box


def test_a_frame_without_an_eligible_candidate_ends_the_run():
    r = rule(frames=3, min_score=0.6)
    assert judge(r, 0, [cand(110, 100)]).state == "pending"
    d = judge(r, 1, [cand(111, 100, score=0.3)])
    assert d.state == "refused" and "score 0.30 < 0.60" in d.why and d.streak == 0
    assert judge(r, 2, []).why == "no candidate"
    assert [judge(r, k, [cand(112, 100)]).state for k in (3, 4, 5)] == ["pending", "pending", "accepted"]


def test_a_jump_between_consecutive_candidates_restarts_the_count():
    r = rule(frames=2)
    assert judge(r, 0, [cand(110, 100)]).state == "pending"
    # 1 / 30 s later the gate allows 1 + 10 / 30 sizes (20 px each): 200 px is a jump
    d = judge(r, 1, [cand(310, 100)])
    assert d.state == "refused" and d.why.startswith("jump of 10.0 sizes") and d.streak == 1
    assert judge(r, 2, [cand(311, 100)]).state == "accepted"


def test_a_candidate_of_another_size_is_refused():
    r = rule(frames=1, max_size_factor=2.0)
    d = judge(r, 0, [cand(100, 100, side=50.0)])
    assert d.state == "refused" and "size x2.50" in d.why
    assert judge(r, 1, [cand(100, 100, side=11.0)]).state == "accepted"  # x0.55: within x2


def test_the_nearest_eligible_candidate_is_taken_not_the_best_scoring():
    r = rule(frames=2)
    far, near = cand(300, 100, score=0.99), cand(120, 100, score=0.96)
    assert judge(r, 0, [far, near]).candidate == near.box
    # the run goes on from its own last candidate: the look-alike still loses
    assert judge(r, 1, [cand(302, 100, 0.99), cand(123, 100, 0.96)]).candidate == cand(123, 100).box


def test_the_search_widens_with_time_and_expires():
    r = Reacquirer(ReacquireConfig(max_s=4.0, widen_s=2.0), BoxGateConfig())
    r.begin(LAST, 10.0)
    assert (r.widen(10.0), r.widen(11.0), r.widen(13.0)) == (0.0, 0.5, 1.0)
    assert not r.expired(14.0) and r.expired(14.01)
    r.end()
    assert not r.expired(20.0)


def test_the_config_rejects_unknown_keys_and_bad_values():
    cfg = from_dict(CompanionConfig, {"tracking": {"reacquire": {"frames": 5, "max_s": 3}}})
    assert (cfg.tracking.reacquire.frames, cfg.tracking.reacquire.max_s) == (5, 3.0)
    assert CompanionConfig().tracking.reacquire.enabled  # on by default
    with pytest.raises(ConfigError, match="reacquire"):
        from_dict(CompanionConfig, {"tracking": {"reacquire": {"max_seconds": 3}}})
    for bad in ({"frames": 0}, {"max_size_factor": 1.0}, {"min_score": 1.5}, {"max_s": 0}):
        with pytest.raises((ConfigError, ValueError)):
            from_dict(CompanionConfig, {"tracking": {"reacquire": bad}})


class RedetectingBlob(BlobTracker):
    """BlobTracker with a re-detection mode: the bright pixels in a window around ``around`` that
    grows from the normal search (40 px margin) to the whole frame with ``widen``."""

    can_redetect = True
    accepts_search_box = True

    def __init__(self) -> None:
        super().__init__()
        self.redetect_calls: list[float] = []

    def set_search_box(self, box: Box) -> None:
        self.box = box

    def redetect(self, frame, around, widen):
        self.redetect_calls.append(widen)
        m = int(40 + widen * frame.shape[1])
        x0, y0 = max(int(around.x_px) - m, 0), max(int(around.y_px) - m, 0)
        x1, y1 = int(around.x_px + around.w_px) + m, int(around.y_px + around.h_px) + m
        ys, xs = np.nonzero(frame[y0:y1, x0:x1, 0] > 128)
        if xs.size == 0:
            return []
        return [
            TrackerOutput(
                Box.from_corners((x0 + xs.min(), y0 + ys.min(), x0 + xs.max() + 1, y0 + ys.max() + 1)), 1.0
            )
        ]


HIDE = range(20, 90)  # frames (30 fps) without the target: 0.67 s to 3 s (it leaves the view at 3.7 s)


def _hidden_camera(rig) -> None:
    dark = np.full((240, 320, 3), 20, np.uint8)
    rig.camera_src.bad_frames.update({k: dark for k in HIDE})


def _setpoints(rig, t0=-1.0):
    return [m for t, m in rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED") if t >= t0]


def test_a_hidden_target_is_lost_held_searched_for_and_re_acquired(tmp_path):
    cfg = CompanionConfig()
    cfg.safety.coast_s = 0.5
    cfg.tracking.reacquire = ReacquireConfig(max_s=8.0, frames=3)
    log_path = tmp_path / "flight.jsonl"
    tracker = RedetectingBlob()
    with make_rig(14761, 14762, tracker=tracker, config=cfg, log_path=log_path) as rig:
        rig.companion.pipeline.reacquire = Reacquirer(cfg.tracking.reacquire, cfg.tracking.box_gate)
        _hidden_camera(rig)
        rig.step(n=3)
        assert rig.companion.request_track(rig.camera_src.true_box(rig.clock.now_s()), rig.clock.now_s())
        rig.step(n=340)  # 3.4 s
        sup = rig.companion.supervisor
        states = [c.new.value for c in sup.changes]
        assert states == ["ACTIVE", "COASTING", "LOST", "ACTIVE"], states
        assert sup.changes[-1].why == "target re-acquired"
        t_lost, t_back = sup.changes[2].t_s, sup.changes[3].t_s
        assert HIDE.stop / 30.0 < t_back < HIDE.stop / 30.0 + 0.5  # three frames after it reappears
        # held while searching (zero velocity), following again afterwards
        held = [
            m for t, m in rig.autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED") if t_lost + 0.1 < t < t_back
        ]
        assert held and all((m.vx, m.vy, m.yaw_rate) == (0.0, 0.0, 0.0) for m in held)
        assert any(abs(m.yaw_rate) > 1e-3 or abs(m.vy) > 1e-3 for m in _setpoints(rig, t_back + 0.2))
        texts = [m.text for _, m in rig.gcs_of_type("STATUSTEXT")]
        assert any(t.startswith("target lost: holding") for t in texts)
        assert any(t.startswith("searching for the target") for t in texts)
        assert "target re-acquired: following" in texts
        assert tracker.redetect_calls and max(tracker.redetect_calls) == 1.0  # widened to the widest
        assert rig.companion.stats.target_reacquisitions == 1
        truth = rig.camera_src.true_box(rig.clock.now_s())
        assert rig.companion.pipeline.last_valid.box.iou(truth) > 0.5
    rig.companion.log_writer.close()
    lines = [json.loads(s) for s in log_path.read_text().splitlines()[1:]]
    recs = [x for x in lines if x.get("type") == REACQUIRE_RECORD]
    assert [r["state"] for r in recs[-3:]] == ["pending", "pending", "accepted"]
    assert any(r["state"] == "refused" and r["why"] == "no candidate" for r in recs)
    assert all(r["status"] == "LOST" and r["reason"].startswith("reacquire_") for r in recs[:-1])
    assert (recs[-1]["status"], recs[-1]["reason"]) == ("ACTIVE", REACQUIRED_REASON)
    # the frame records: none for the search frames (the estimate stays what it was at LOST), one
    # valid record for the frame the target was re-acquired on
    frames = [x for x in lines if x.get("type") in ("result", "flight_frame")]
    back = [x for x in frames if x.get("reason") == REACQUIRED_REASON]
    assert len(back) == 1 and back[0]["status"] == "ACTIVE" and back[0]["valid"]
    assert back[0]["frame_index"] == recs[-1]["frame_index"]
    searched = {r["frame_index"] for r in recs[:-1]}
    assert not any(x["frame_index"] in searched for x in frames)


def test_a_target_that_does_not_come_back_is_given_up_after_max_s():
    cfg = CompanionConfig()
    cfg.safety.coast_s = 0.5
    cfg.tracking.reacquire = ReacquireConfig(max_s=1.0)
    with make_rig(14763, 14764, tracker=RedetectingBlob(), config=cfg) as rig:
        rig.companion.pipeline.reacquire = Reacquirer(cfg.tracking.reacquire, cfg.tracking.box_gate)
        rig.camera_src.bad_frames.update({k: np.full((240, 320, 3), 20, np.uint8) for k in range(20, 400)})
        rig.step(n=3)
        rig.companion.request_track(rig.camera_src.true_box(rig.clock.now_s()), rig.clock.now_s())
        rig.step(n=300)
        assert [c.new.value for c in rig.companion.supervisor.changes] == ["ACTIVE", "COASTING", "LOST"]
        assert not rig.companion.pipeline.active  # gave up: stopped as before re-acquisition existed
        texts = [m.text for _, m in rig.gcs_of_type("STATUSTEXT")]
        assert "target not re-acquired in 1 s: holding" in texts


def test_a_tracker_that_cannot_re_detect_is_said_at_start_up(caplog):
    from companion.factory import reacquirer

    t = CompanionConfig().tracking
    with caplog.at_level("WARNING"):
        assert reacquirer(t, BlobTracker()) is None
    assert "cannot re-detect" in caplog.text
    assert isinstance(reacquirer(t, RedetectingBlob()), Reacquirer)
    t.reacquire.enabled = False
    assert reacquirer(t, RedetectingBlob()) is None
