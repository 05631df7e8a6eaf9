"""Every learned kind is one registration that loading, training and the registry all read."""

import inspect

import pytest

from pvtpp.registries import LEARNED_KINDS, PREDICTORS, learned_kind


@pytest.mark.parametrize("kind", sorted(LEARNED_KINDS))
def test_a_learned_kind_names_its_parts_and_they_agree(kind):
    from pvtpp.predictors.loading import build_network, detect_layout
    from pvtpp.train.config import NetConfig

    spec = learned_kind(kind)
    assert spec.kind == kind
    cls = PREDICTORS.load(spec.predictor_id)
    assert cls is spec.predictor_class() and cls.kind == kind and cls.name == spec.predictor_id
    assert cls.requires_features == spec.uses_visual_features
    # the training config's fields the kind lists are exactly the network constructor's arguments
    params = inspect.signature(spec.network_class()).parameters
    assert sorted(spec.net_args) == sorted(params)
    net = build_network(kind, **NetConfig(kind=kind).network_kwargs())
    state = net.state_dict()
    assert detect_layout(state) == kind and spec.signature_key in state
    # the sizes read back from a state dict rebuild the same network
    assert set(build_network(kind, **type(net).sizes_from_state(state)).state_dict()) == set(state)
    assert callable(spec.actor_class().from_config)


def test_unknown_kinds_are_named():
    from pvtpp.config import ConfigError, from_dict
    from pvtpp.train.config import NetConfig

    with pytest.raises(ValueError, match="unknown predictor network kind 'lstm'"):
        learned_kind("lstm")
    with pytest.raises(ConfigError, match="net.kind must be one of 'motion', 'visual', 'joint', 'kalman'"):
        from_dict(NetConfig, {"kind": "lstm"}, prefix="net")
