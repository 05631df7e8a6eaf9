"""pvtpp-m without torch: the .npz beside each shipped motion checkpoint gives the torch path's forecasts."""

import io
from pathlib import Path

import numpy as np
import pytest

from pvtpp.predictors.learned import DEFAULT_MOTION_CHECKPOINT, MotionPredictor
from pvtpp.predictors.loading import (
    CheckpointError,
    NumpyMotionNet,
    read_numpy_weights,
    read_predictor_checkpoint,
    write_numpy_weights,
)
from pvtpp.types import Box, TrackResult
from tests.blocked_imports import stdout_without

WEIGHTS = DEFAULT_MOTION_CHECKPOINT.parent
SHIPPED_MOTION = [WEIGHTS / "pvtpp_m.pt", WEIGHTS / "pvtpp_m_raw.pt", WEIGHTS / "pvtpp_m_v2.pt"]
#: the motion convention each records (``net.motion_convention``; the first two predate the field)
CONVENTION = {"pvtpp_m.pt": "project", "pvtpp_m_raw.pt": "project", "pvtpp_m_v2.pt": "project"}


def _forecasts(pred):
    """Forecasts of a curving, accelerating target tracked at a 3-frame gap."""
    pred.reset(Box(100, 80, 40, 30), 0)
    out = []
    for i, f in enumerate(range(3, 60, 3)):
        box = Box(100 + 2.0 * f + 0.05 * f * f, 80 + 10 * np.sin(f / 9), 40 + 0.2 * f, 30)
        pred.update(TrackResult(f, box, 1.0, f / 30, (f + 3) / 30))
        if i >= 2:
            out.append([p.box.to_center() for p in pred.predict([f + 1.5, f + 3, f + 5])])
    return np.array(out)


@pytest.mark.parametrize("pt", SHIPPED_MOTION, ids=lambda p: p.name)
def test_the_shipped_npz_is_current_and_forecasts_exactly_as_the_torch_checkpoint(pt, tmp_path):
    npz = pt.with_suffix(".npz")
    # re-write with pvtpp.predictors.loading.write_numpy_weights(pt) after retraining
    read_numpy_weights(npz, "motion", source=pt)
    torch_path = MotionPredictor(checkpoint=pt)
    numpy_path = MotionPredictor(checkpoint=npz)
    assert isinstance(numpy_path.network, NumpyMotionNet)
    assert numpy_path.schedule == torch_path.schedule
    assert numpy_path.motion_factor == torch_path.motion_factor
    assert numpy_path.motion_convention == torch_path.motion_convention == CONVENTION[pt.name]
    a, b = _forecasts(torch_path), _forecasts(numpy_path)
    assert np.abs(np.diff(a[:, :, 0], axis=0)).max() > 1  # the forecasts move
    np.testing.assert_array_equal(a, b)
    # and the module itself (not the fused path) agrees to float32 rounding
    module = MotionPredictor(checkpoint=pt, fast_path=False)
    np.testing.assert_allclose(_forecasts(module), b, atol=1e-3)
    # writing again gives the same weights
    again = write_numpy_weights(pt, tmp_path / "again.npz")
    with np.load(again) as x, np.load(npz) as y:
        assert sorted(x.files) == sorted(y.files)
        for name in x.files:
            np.testing.assert_array_equal(x[name], y[name])


def test_a_stale_or_foreign_npz_is_refused(tmp_path):
    stale = write_numpy_weights(SHIPPED_MOTION[1], tmp_path / "m.npz")
    with pytest.raises(CheckpointError, match="written from another"):
        read_numpy_weights(stale, source=SHIPPED_MOTION[0])
    with pytest.raises(CheckpointError, match="expected visual"):
        read_predictor_checkpoint(stale, expect_kind="visual")
    with pytest.raises(CheckpointError, match="only motion"):
        write_numpy_weights(WEIGHTS / "pvtpp_v.pt", tmp_path / "v.npz")
    bad = tmp_path / "bad.npz"
    np.savez(bad, meta=np.array('{"format": "other"}'))
    with pytest.raises(CheckpointError, match="not a NumPy predictor file"):
        read_numpy_weights(bad)


def test_pvtpp_m_runs_on_its_npz_when_torch_is_not_importable():
    expected = _forecasts(MotionPredictor())
    code = (
        "import numpy as np, pvtpp\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from test_numpy_weights import _forecasts\n"
        "p = pvtpp.load_predictor('pvtpp-m')\n"
        "np.save(sys.stdout.buffer, _forecasts(p))\n"
        "assert 'torch' not in sys.modules\n"
    )
    np.testing.assert_array_equal(np.load(io.BytesIO(stdout_without(["torch"], code))), expected)
