"""The onboard runtime without torch (the 3.8 run; on 3.11 with the extras blocked): the classical
predictors and ``pvtpp-m`` on its NumPy weights keep the predictor contract, and the ONNX trackers
(plain and adaptive) keep the tracker contract and follow the target of a synthetic aerial sequence."""

from __future__ import annotations

from tests.blocked_imports import NOT_ONBOARD, run_without

_CODE = """
from pvtpp.predictors.conformance import check_predictor
from pvtpp.trackers import load_tracker
from pvtpp.trackers.conformance import check_tracker, default_sequence

for name in ("none", "kf", "pvt-dual-kf", "pvtpp-m"):
    check_predictor(name)
frames, boxes = default_sequence(seed=3, n_frames=16)
for name in ("siamrpn-tiny-onnx", "siamrpn-tiny-onnx-adaptive-v1"):  # the default's update, on ONNX
    check_tracker(lambda: load_tracker(name))
    tracker = load_tracker(name)
    tracker.init(frames[0], boxes[0])
    ious = [tracker.track(f).box.iou(b) for f, b in zip(frames[1:], boxes[1:])]
    print(min(ious), sum(ious) / len(ious))
"""


def test_torch_free_predictors_and_the_onnx_tracker_keep_their_contracts_and_track():
    out = run_without(NOT_ONBOARD, _CODE)
    assert out.returncode == 0, out.stderr.decode()[-3000:]
    figures = list(map(float, out.stdout.split()))
    assert len(figures) == 4, out.stdout
    for worst, mean in zip(figures[::2], figures[1::2]):
        assert worst > 0.5 and mean > 0.7, (worst, mean)
