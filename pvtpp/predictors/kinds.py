"""What a learned predictor kind is made of: one :class:`LearnedKind` per network.

A kind (``motion`` P_M, ``visual`` P_V, ``joint`` P_MV) names everything the rest of the project
needs to find: the network class (:mod:`pvtpp.models.predictors`), the :class:`Predictor` that
wraps it (:mod:`pvtpp.predictors.learned`), the training actor (:mod:`pvtpp.train.actors`), the
checkpoint ``kind`` name and the ``state_dict`` key that tells its layout apart, the training
config fields its constructor takes, and whether training needs visual features. Loading
(:mod:`pvtpp.predictors.loading`), training (:mod:`pvtpp.train.run`, :class:`NetConfig`) and the
predictor registry read these; the kinds are registered in :mod:`pvtpp.registries`
(``register_learned_kind``). Adding a learned predictor = one model module + one registration.

Targets are ``"module:attr"`` strings (imported when used): this module imports no torch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from pvtpp.registry import import_target

__all__ = ["LearnedKind"]


@dataclass(frozen=True)
class LearnedKind:
    #: the checkpoint's ``kind`` and the training config's ``net.kind``
    kind: str
    #: the predictor registry id
    predictor_id: str
    #: "module:attr" of the :class:`~pvtpp.predictors.learned.LearnedPredictor` subclass
    predictor: str
    #: "module:attr" of the network (an ``nn.Module`` with a ``sizes_from_state`` classmethod)
    network: str
    #: "module:attr" of the training actor (a class with a ``from_config`` classmethod)
    actor: str
    #: a ``state_dict`` key that only this layout has (detects the kind of an official checkpoint)
    signature_key: str
    #: the :class:`~pvtpp.train.config.NetConfig` fields the network's constructor takes, in order
    net_args: tuple[str, ...]
    #: True when training needs template / search features (a tracker's, or random ones)
    uses_visual_features: bool = False
    #: how missing motions are padded (the schedule its checkpoints record)
    pad: Literal["replicate", "zeros"] = "replicate"
    description: str = ""

    def network_class(self) -> Any:
        return import_target(self.network)

    def predictor_class(self) -> Any:
        return import_target(self.predictor)

    def actor_class(self) -> Any:
        return import_target(self.actor)
