"""Latency-compensating predictors: the contract is in :mod:`pvtpp.predictors.base`."""

from pvtpp.predictors.base import Predictor

__all__ = ["Predictor"]
