"""``kf-joint`` (KF‡): the shipped diagonals run the KF equations (one update by hand)."""

import numpy as np

import pvtpp
from pvtpp.predictors.kalman import KalmanParams, KalmanPredictor
from pvtpp.types import Box, TrackResult


def test_shipped_kf_joint_filter_equations_by_hand():
    """``kf-joint`` runs the KF equations with its shipped diagonals: one update by hand."""
    pred = pvtpp.load_predictor("kf-joint")
    p = pred.params
    assert pred.checkpoint_path.name == "kf_joint.pt"
    assert p != KalmanParams() and p != pvtpp.load_predictor("kf-learned").params
    b0, b1 = Box(100, 50, 40, 30), Box(106, 52, 40, 30)
    pred.reset(b0, 0, (640, 480))
    pred.update(TrackResult(2, b1, 1.0, 0.0, 0.0))
    # predict with dt = 2 from x0 = [b0, 0], P0; update with z = b1 (H = [I 0])
    dt = 2.0
    x = np.array([*b0.to_xywh(), 0, 0, 0, 0], dtype=float)
    P = np.diag(p.p0_diag)
    F = np.eye(8)
    F[range(4), range(4, 8)] = dt
    x, P = F @ x, F @ P @ F.T + dt * dt * np.diag(p.q_diag)
    K = P[:, :4] @ np.linalg.inv(P[:4, :4] + np.diag(p.r_diag))
    x = x + K @ (np.array(b1.to_xywh()) - x[:4])
    (out,) = pred.predict([5])
    np.testing.assert_allclose(out.box.to_xywh(), x[:4] + 3 * x[4:], rtol=1e-12)
    assert isinstance(pred, KalmanPredictor)


def test_kf_joint_constant_velocity_within_a_pixel_after_its_warm_up():
    """KF‡'s learned measurement noise is larger than KF's (r 7-32 vs 10, velocity q 0.2-1.1 vs 1:
    it trusts the tracker's jittery boxes less), so its velocity converges more slowly: after the
    acceptance's 12 updates it is within a pixel at gaps 2, 3 and 5, but at gap 1 (12 frames of
    history) it lags up to 2.36 px at 6 px/frame; after 24 updates, 0.33 px."""
    from tests.pvtpp.predictors.test_constant_velocity import _feed

    for v in [(3.0, -2.0), (-6.0, 1.5), (0.8, 0.0)]:
        for gap, steps in ((1, 24), (2, 12), (3, 12), (5, 12)):
            pred = pvtpp.load_predictor("kf-joint")
            last, truth = _feed(pred, *v, gap, steps=steps)
            offsets = [1, 2, 3, gap, 2 * gap, 2 * gap + 1.5]
            for o, p in zip(offsets, pred.predict([last + o for o in offsets])):
                err = max(abs(a - b) for a, b in zip(p.box.to_xywh(), truth(last + o).to_xywh()))
                assert err < 1.0, (v, gap, o, err)
