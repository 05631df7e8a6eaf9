"""The predictor contract as an importable check (Gymnasium's ``check_env`` style).

:func:`check_predictor` feeds a predictor (a registry id, a factory, or an instance) a short
constant-velocity track with gaps and raises :class:`~pvtpp.trackers.conformance.ConformanceError`
naming the first breach of the :class:`~pvtpp.predictors.base.Predictor` contract: ``predict``
before ``reset`` raises RuntimeError; right after ``reset`` it returns the init box
(``source=INIT``); after updates, one valid :class:`Prediction` per target, in order, stamped with
the latest frame and its ``t_done_s``; ``predict_at_time`` agrees with ``predict``; an update that
is not after the latest frame raises ValueError; a pre-forecast is None or a valid box.
Predictors with ``requires_features`` get seeded random 256-channel features.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from pvtpp.predictors.base import Predictor
from pvtpp.trackers.base import TrackerFeatures
from pvtpp.trackers.conformance import ConformanceError
from pvtpp.types import Box, Prediction, PredictionSource, TrackResult

__all__ = ["ConformanceError", "check_predictor"]

_INIT = Box(200, 150, 50, 40)
_FRAMES = (2, 4, 5, 7, 9)


def _require(ok: bool, what: str) -> None:
    if not ok:
        raise ConformanceError(what)


def _raises(exc: type[Exception], fn: Callable[[], Any]) -> bool:
    try:
        fn()
    except exc:
        return True
    return False


def check_predictor(predictor: str | Predictor | Callable[..., Predictor], fps: float = 30.0) -> None:
    """Check the predictor contract; raise :class:`ConformanceError` at the first breach.

    ``predictor``: a registry id (its ``name`` must be that id), a factory called with ``fps=``,
    or an instance (not yet reset).
    """
    if isinstance(predictor, str):
        from pvtpp.registries import PREDICTORS

        pred = PREDICTORS.load(predictor)(fps=fps)
        name = predictor
    else:
        pred = predictor if isinstance(predictor, Predictor) else predictor(fps=fps)
        name = getattr(pred, "name", "") or type(pred).__name__
    _require(isinstance(pred, Predictor), f"{name}: built a {type(pred).__name__}, not a Predictor")
    if isinstance(predictor, str):
        _require(pred.name == predictor, f"{name}: its name is {pred.name!r}")
    _require(_raises(RuntimeError, lambda: pred.predict([1])), f"{name}: predict before reset did not raise")
    pred.reset(_INIT, 0, (640, 480))
    got = pred.predict([1])
    _require(len(got) == 1, f"{name}: {len(got)} forecasts for 1 target")
    first = got[0]
    _require(
        first.source == PredictionSource.INIT and first.box == _INIT,
        f"{name}: after reset it forecast {first.box} ({first.source}), not the init box",
    )
    feats_of = _features() if pred.requires_features else None
    for i, f in enumerate(_FRAMES):
        feats = feats_of(i == 0) if feats_of is not None else None
        pred.update(TrackResult(f, Box(200 + 3 * f, 150 - f, 50, 40), 0.9, f / fps, (f + 1.5) / fps), feats)
    targets = [10, 11, 12.5, 9]
    out = pred.predict(targets)
    _require(len(out) == len(targets), f"{name}: {len(out)} forecasts for {len(targets)} targets")
    for t, p in zip(targets, out):
        _require(
            isinstance(p, Prediction) and p.target_frame == t and p.based_on_frame == _FRAMES[-1],
            f"{name}: forecast {p} is not for target {t} based on frame {_FRAMES[-1]}",
        )
        _require(p.box.is_valid(), f"{name}: target {t}: invalid box {p.box}")
        _require(
            math.isclose(p.t_made_s, (_FRAMES[-1] + 1.5) / fps, rel_tol=1e-6, abs_tol=1e-12),
            f"{name}: target {t}: t_made_s {p.t_made_s} is not the latest result's t_done_s",
        )
    _require(
        pred.predict_at_time(11 / fps).box == out[1].box, f"{name}: predict_at_time disagrees with predict"
    )
    _require(
        _raises(ValueError, lambda: pred.update(TrackResult(9, Box(1, 1, 5, 5), 1.0, 0.3, 0.3), None)),
        f"{name}: an update that is not after the latest frame did not raise ValueError",
    )
    hint = pred.pre_forecast(11)
    _require(hint is None or hint.is_valid(), f"{name}: pre-forecast {hint} is not a valid box")


def _features() -> Callable[[bool], TrackerFeatures]:
    """Seeded random features: the template with the first update only, a search every time."""
    import torch

    gen = torch.Generator().manual_seed(0)
    template = torch.randn(1, 256, 7, 7, generator=gen)
    return lambda first: TrackerFeatures(
        template if first else None, torch.randn(1, 256, 31, 31, generator=gen)
    )
