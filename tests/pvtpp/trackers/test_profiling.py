"""Profiling with a predictor, on a virtual clock that the fake components advance."""

import pytest

from pvtpp.clock import VirtualClock
from pvtpp.predictors.base import Predictor
from pvtpp.trackers.base import Tracker
from pvtpp.trackers.profiling import measure, to_profile
from pvtpp.types import Prediction, PredictionSource, TrackerOutput


class _TimedTracker(Tracker):
    """Returns the init box; each call advances the virtual clock by a known amount."""

    name = "timed"

    def __init__(self, clock, init_ms, track_ms):
        self.clock, self.init_ms, self.track_ms, self.calls = clock, init_ms, track_ms, 0

    def init(self, frame, box):
        self.box = box
        self.clock.advance_s(self.init_ms / 1000)

    def track(self, frame):
        self.clock.advance_s(self.track_ms[self.calls % len(self.track_ms)] / 1000)
        self.calls += 1
        return TrackerOutput(self.box, 1.0)


class _TimedPredictor(Predictor):
    def __init__(self, clock, fps=30.0):
        super().__init__(fps)
        self.clock = clock

    def reset(self, init_box, frame_index=0, image_size_px=None):
        self.last = init_box

    def update(self, result, features=None):
        self.last = result.box
        self.clock.advance_s(0.002)

    def predict(self, target_frames):
        self.clock.advance_s(0.001)
        return [Prediction(f, self.last, PredictionSource.PREDICTOR, 0) for f in target_frames]

    def predict_at_time(self, t_s):
        return self.predict([t_s * self.fps])[0]


def test_measured_latencies_become_a_replayable_profile():
    clock = VirtualClock()
    tr = _TimedTracker(clock, 80.0, [20.0, 40.0])
    m = measure(tr, clock, n_frames=5, width_px=160, height_px=120, predictor=_TimedPredictor(clock))
    assert m.init_ms == pytest.approx(80.0)
    assert m.track_ms == pytest.approx([20.0, 40.0, 20.0, 40.0])
    assert m.predictor_ms == pytest.approx([3.0] * 4)
    prof = to_profile(m, "box-timed", "timed", "box")
    assert prof.init.ms == pytest.approx(80.0) and prof.track.trace_ms == pytest.approx(
        [20.0, 40.0, 20.0, 40.0]
    )
    assert prof.predictor.nominal_ms == pytest.approx(3.0)
    fit = to_profile(m, "box-timed", "timed", "box", kind="normal")
    assert fit.track.mean_ms == pytest.approx(30.0) and fit.track.std_ms == pytest.approx(10.0)
    assert fit.track.min_ms == pytest.approx(20.0) and fit.track.max_ms == pytest.approx(40.0)
    with pytest.raises(ValueError, match="trace' or 'normal"):
        to_profile(m, "x", "timed", "box", kind="gamma")


def test_pvtpp_profile_runs_an_onnx_tracker_on_the_providers_given(tmp_path, capsys):
    from pvtpp.bench.latency import load_profile
    from pvtpp.cli import main

    out = tmp_path / "p.yaml"
    argv = ["profile", "siamrpn-tiny-onnx", "--predictor", "pvtpp-m-onnx", "--frames", "3", "--out", str(out)]
    assert main([*argv, "--providers", "CPUExecutionProvider", "--device", "auto"]) == 0
    assert load_profile(out).model == "siamrpn-tiny-onnx+pvtpp-m-onnx"
    capsys.readouterr()
    # a provider this onnxruntime lacks is an error here, not a silent fall-back to the CPU
    assert main([*argv, "--providers", "TensorrtExecutionProvider,CPUExecutionProvider"]) == 2
    assert "TensorrtExecutionProvider not available" in capsys.readouterr().err
    torch_argv = ["profile", "siamrpn-tiny-v1", "--frames", "2", "--out", str(out)]
    assert main([*torch_argv, "--providers", "CPUExecutionProvider"]) == 2
    assert "--providers: tracker siamrpn-tiny-v1 is not an ONNX tracker" in capsys.readouterr().err
