"""Checkpoint loading: official layouts with random tensors, project checkpoints, bad files."""

import pickle

import pytest
import torch

import pvtpp
from pvtpp.models.predictors import JointPredictorNet, MotionPredictorNet, VisualPredictorNet
from pvtpp.predictors.learned import JointPredictor, MotionPredictor, VisualPredictor
from pvtpp.predictors.loading import CheckpointError, read_predictor_checkpoint

LAYOUTS = {
    "motion": (MotionPredictorNet, MotionPredictor),
    "visual": (VisualPredictorNet, VisualPredictor),
    "joint": (JointPredictorNet, JointPredictor),
}


def _official_checkpoint(kind, module_prefix, seed=0):
    """An official-style release: tracker tensors plus random predictor tensors, wrapped."""
    g = torch.Generator().manual_seed(seed)
    sd = {}
    for k, v in LAYOUTS[kind][0]().state_dict().items():
        if v.dtype == torch.int64:
            sd[k] = torch.randint(0, 1000, v.shape, generator=g)
        else:
            sd[k] = torch.randn(v.shape, generator=g)
    prefix = "module." if module_prefix else ""
    full = {f"{prefix}predictor.{k}": v for k, v in sd.items()}
    full[f"{prefix}backbone.layer0.0.weight"] = torch.randn(44, 3, 3, 3, generator=g)
    full[f"{prefix}neck.downsample2.downsample.0.weight"] = torch.randn(256, 44, 1, 1, generator=g)
    return {"epoch": 99, "state_dict": full, "optimizer": {"state": {}, "param_groups": []}}, sd


@pytest.mark.parametrize("kind", sorted(LAYOUTS))
@pytest.mark.parametrize("module_prefix", [False, True])
def test_official_checkpoint_loads_and_round_trips_exactly(tmp_path, kind, module_prefix):
    ckpt, sd = _official_checkpoint(kind, module_prefix)
    path = tmp_path / f"{kind}.pth"
    torch.save(ckpt, path)
    pred = pvtpp.load_predictor(path)
    assert isinstance(pred, LAYOUTS[kind][1])
    loaded = pred.network.state_dict()
    assert list(loaded) == list(sd)
    for k, v in sd.items():
        assert torch.equal(loaded[k], v), k
    # back out in the official layout and in again: identical again
    again = tmp_path / "again.pth"
    torch.save({"state_dict": {f"predictor.{k}": v for k, v in loaded.items()}}, again)
    for k, v in read_predictor_checkpoint(again).network.state_dict().items():
        assert torch.equal(v, sd[k]), k


def test_bare_state_dict_and_sizes_inferred(tmp_path):
    net = MotionPredictorNet(hidden_1=16, hidden_2=8, hidden_3=8, num_output=5)
    path = tmp_path / "bare.pth"
    torch.save(net.state_dict(), path)
    loaded = read_predictor_checkpoint(path)
    assert loaded.kind == "motion" and loaded.source == "official"
    assert loaded.net_kwargs == {"hidden_1": 16, "hidden_2": 8, "hidden_3": 8, "num_output": 5}
    assert pvtpp.load_predictor(path).num_heads == 5


def test_mismatched_checkpoint_lists_missing_and_unexpected_keys(tmp_path):
    _, sd = _official_checkpoint("motion", False)
    del sd["mid_hidden.0.bias"]
    sd["extra_layer.weight"] = torch.zeros(3)
    path = tmp_path / "bad.pth"
    torch.save({"state_dict": {f"predictor.{k}": v for k, v in sd.items()}}, path)
    with pytest.raises(CheckpointError) as err:
        pvtpp.load_predictor(path)
    msg = str(err.value)
    assert "missing keys ['mid_hidden.0.bias']" in msg
    assert "unexpected keys ['extra_layer.weight']" in msg
    assert str(path) in msg


def test_checkpoint_of_no_layout_reports_every_layout(tmp_path):
    path = tmp_path / "other.pth"
    torch.save({"state_dict": {"predictor.foo.weight": torch.zeros(2)}}, path)
    with pytest.raises(CheckpointError) as err:
        pvtpp.load_predictor(path)
    msg = str(err.value)
    assert "matches no predictor layout" in msg
    for kind in ("motion", "visual", "joint"):
        assert f"as {kind}: missing keys [" in msg
    assert "'foo.weight'" in msg


def test_shape_mismatch_is_reported(tmp_path):
    _, sd = _official_checkpoint("motion", False)
    sd["temporal.0.weight"] = torch.zeros(64, 64, 5)
    path = tmp_path / "shape.pth"
    torch.save({"state_dict": {f"predictor.{k}": v for k, v in sd.items()}}, path)
    with pytest.raises(CheckpointError, match="tensor shapes do not match the motion network"):
        pvtpp.load_predictor(path)


class _Evil:
    def __reduce__(self):
        return (print, ("pwned",))


def test_hostile_pickle_is_refused(tmp_path):
    path = tmp_path / "evil.pth"
    with open(path, "wb") as fh:
        pickle.dump({"state_dict": _Evil()}, fh, protocol=2)
    with pytest.raises(CheckpointError, match="refused to load"):
        pvtpp.load_predictor(path)


def test_truncated_and_missing_files(tmp_path):
    ckpt, _ = _official_checkpoint("motion", False)
    path = tmp_path / "trunc.pth"
    torch.save(ckpt, path)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="trunc.pth"):
        pvtpp.load_predictor(path)
    with pytest.raises(CheckpointError, match="neither a checkpoint file nor a registered predictor"):
        pvtpp.load_predictor(tmp_path / "nope.pth")


def test_wrong_kind_for_predictor_class(tmp_path):
    ckpt, _ = _official_checkpoint("joint", False)
    path = tmp_path / "joint.pth"
    torch.save(ckpt, path)
    with pytest.raises(CheckpointError, match="holds a joint predictor, expected motion"):
        MotionPredictor(checkpoint=path)


def test_registry_ids_build_predictors():
    for pid in ("none", "kf", "pvt-dual-kf", "kf-learned", "kf-joint", "pvtpp-m"):
        p = pvtpp.load_predictor(pid)
        assert p.name == pid
    p = pvtpp.load_predictor("pvtpp-m")
    assert p.checkpoint_path is not None and p.checkpoint_path.name == "pvtpp_m.pt"


def test_pvtpp_m_v2_ships_its_weights_and_training_config():
    """``pvtpp-m-v2`` loads its own weights (the bare ``pvtpp-m`` stays the first P_M), trained as
    its shipped YAML says: warm-started from pvtpp_m.pt on the synthetic data mixed with flight logs."""
    from pvtpp.config import load_config
    from pvtpp.predictors.loading import _torch_load
    from pvtpp.registries import PREDICTORS
    from pvtpp.train.config import TrainConfig

    p = pvtpp.load_predictor("pvtpp-m-v2")
    assert p.name == "pvtpp-m-v2" and p.checkpoint_path is not None
    assert p.checkpoint_path.name == "pvtpp_m_v2.pt"
    assert PREDICTORS.resolve("pvtpp-m").target == "pvtpp.predictors.learned:MotionPredictor"
    shipped = load_config(TrainConfig, p.checkpoint_path.with_suffix(".yaml"))
    assert shipped.init_checkpoint.endswith("pvtpp_m.pt")
    assert [m.source for m in shipped.data.mix] == ["flight-logs"]
    from pvtpp.config import to_dict

    assert _torch_load(p.checkpoint_path)["config"] == to_dict(shipped)


def test_release_without_batchnorm_counters_loads(tmp_path):
    _, sd = _official_checkpoint("visual", True)
    path = tmp_path / "old.pth"
    torch.save(
        {"state_dict": {f"module.predictor.{k}": v for k, v in sd.items() if "num_batches" not in k}}, path
    )
    loaded = pvtpp.load_predictor(path).network.state_dict()
    for k, v in sd.items():
        if "num_batches" not in k:
            assert torch.equal(loaded[k], v), k
