"""Latency-compensating predictors: the contract is in :mod:`pvtpp.predictors.base`."""

from __future__ import annotations

from pathlib import Path

from pvtpp.predictors.base import Predictor

__all__ = ["Predictor", "shipped_weights"]


def shipped_weights(name: str) -> Path | None:
    """The weights file the registered predictor ``name`` (an id, alias or bare name) loads when
    no checkpoint is given: its class's ``default_checkpoint``; None for predictors without
    weights and unknown ids."""
    from pvtpp.registries import PREDICTORS

    if name not in PREDICTORS:
        return None
    cls = PREDICTORS.load(name)
    if not (isinstance(cls, type) and issubclass(cls, Predictor)):
        raise TypeError(f"predictor {name!r} is registered as {cls!r}, not a Predictor class")
    return cls.default_checkpoint
