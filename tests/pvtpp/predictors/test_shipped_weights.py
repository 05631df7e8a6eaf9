"""Which weights a predictor id loads when no checkpoint is given: one table, read from the
registered classes (run.json's provenance reads it; a new learned predictor needs no other entry)."""

import hashlib
from pathlib import Path

import pytest

import pvtpp.registries
from missions.provenance import checkpoint_entry
from pvtpp.predictors import shipped_weights
from pvtpp.predictors.kalman import LearnedKalmanPredictor
from pvtpp.registries import LEARNED_KINDS, PREDICTORS
from pvtpp.registry import Registry

REPO = Path(__file__).resolve().parents[3]
#: the learned predictors: every registered kind, and the Kalman filters with learned noise
LEARNED = sorted(
    {k.predictor_id for k in LEARNED_KINDS.values()}
    | {f"{k.predictor_id}-onnx" for k in LEARNED_KINDS.values()}  # their ONNX exports' graphs
    | {"kf-learned", "kf-joint", "pvtpp-m-v2"}
)


@pytest.mark.parametrize("name", LEARNED)
def test_every_learned_predictor_id_resolves_to_a_shipped_file(name):
    path = shipped_weights(name)
    assert path is not None and path.is_file()
    assert path == PREDICTORS.load(name).default_checkpoint
    assert REPO / "pvtpp" / "predictors" / "weights" in path.parents


def test_predictors_without_weights_and_unknown_ids_have_none():
    assert {n for n in PREDICTORS if shipped_weights(n) is not None} == set(LEARNED)
    assert shipped_weights("none") is None
    assert shipped_weights("kf") is None
    assert shipped_weights("no-such-predictor") is None
    assert shipped_weights(str(REPO / "pvtpp" / "predictors" / "weights" / "pvtpp_m.pt")) is None


class _NewLearned(LearnedKalmanPredictor):
    name = "test-learned-v1"
    default_checkpoint = REPO / "pvtpp" / "predictors" / "weights" / "kf_learned.yaml"


def test_a_new_learned_predictor_is_named_in_provenance_by_its_registration_alone(monkeypatch):
    registry = Registry("predictor")
    registry.register("test-learned-v1", f"{__name__}:_NewLearned")
    monkeypatch.setattr(pvtpp.registries, "PREDICTORS", registry)
    entry = checkpoint_entry("predictor", "test-learned", None)  # a bare name: its newest version
    assert entry["checkpoint"] == "pvtpp/predictors/weights/kf_learned.yaml"
    assert entry["shipped"] is True
    assert entry["sha256"] == hashlib.sha256(_NewLearned.default_checkpoint.read_bytes()).hexdigest()


def test_a_registered_target_that_is_not_a_predictor_class_is_refused(monkeypatch):
    registry = Registry("predictor")
    registry.register("odd-v1", "pvtpp.predictors:shipped_weights")
    monkeypatch.setattr(pvtpp.registries, "PREDICTORS", registry)
    with pytest.raises(TypeError, match="not a Predictor class"):
        shipped_weights("odd-v1")
