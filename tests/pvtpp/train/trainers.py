"""One way for the training tests to build a small, quiet :class:`~pvtpp.train.trainer.Trainer`."""

from __future__ import annotations

from typing import Any

from pvtpp.train.trainer import Trainer


def quiet_trainer(
    actor: Any,
    groups: list[dict[str, Any]],
    sampler: Any,
    *,
    batch_size: int,
    epochs: int = 1,
    samples_per_epoch: int | None = None,
    weight_decay: float = 0.0,
    seed: int = 0,
    **kw: Any,
) -> Trainer:
    """A trainer without progress bar or lr decay (clip 10); an epoch is one batch unless told."""
    return Trainer(
        actor,
        groups,
        sampler,
        epochs=epochs,
        batch_size=batch_size,
        samples_per_epoch=samples_per_epoch or batch_size,
        weight_decay=weight_decay,
        grad_clip=10.0,
        decay_epochs=[],
        decay_factor=0.1,
        seed=seed,
        progress=False,
        **kw,
    )
