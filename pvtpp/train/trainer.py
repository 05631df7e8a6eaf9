"""The generic training loop: AdamW, step-decay schedule, gradient clipping, progress bars and
atomic per-epoch checkpoints that can be resumed exactly.

Randomness is explicit: epoch ``e`` draws its samples from ``numpy.random.default_rng([seed, e])``
and seeds torch with ``seed + e``, so a run resumed from epoch ``e`` continues exactly as the
uninterrupted run would.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pvtpp.train.checkpoint import save_atomic
from pvtpp.train.sampling import TemporalSampler

__all__ = ["Trainer", "TrainerState", "lr_factor"]

log = logging.getLogger(__name__)


def lr_factor(epoch: int, decay_epochs: list[int], factor: float) -> float:
    """Multiplier of the initial learning rates in ``epoch`` (0-based): ``factor`` per milestone passed."""
    return factor ** sum(1 for m in decay_epochs if epoch >= m)


@dataclass
class TrainerState:
    epoch: int = 0  # epochs completed
    history: list[dict[str, float]] = field(default_factory=list)


class Trainer:
    """Runs ``actor`` (batch -> (loss, stats)) over batches from ``sampler``.

    ``make_checkpoint(state) -> dict`` builds what is saved after each epoch (the caller adds the
    model, its config and the optimiser state); the file at ``checkpoint_path`` is replaced
    atomically.
    """

    def __init__(
        self,
        actor: Callable,
        param_groups: list[dict[str, Any]],
        sampler: TemporalSampler,
        *,
        epochs: int,
        batch_size: int,
        samples_per_epoch: int,
        weight_decay: float,
        grad_clip: float,
        decay_epochs: list[int],
        decay_factor: float,
        seed: int,
        checkpoint_path: Path | None = None,
        make_checkpoint: Callable[[TrainerState], dict] | None = None,
        progress: bool = True,
    ) -> None:
        self.actor = actor
        self.sampler = sampler
        self.epochs = epochs
        self.batch_size = batch_size
        self.iters_per_epoch = max(1, samples_per_epoch // batch_size)
        self.grad_clip = grad_clip
        self.decay_epochs = list(decay_epochs)
        self.decay_factor = decay_factor
        self.seed = seed
        self.checkpoint_path = checkpoint_path
        self.make_checkpoint = make_checkpoint
        self.progress = progress
        for g in param_groups:
            g.setdefault("initial_lr", g["lr"])
        self.optimizer = torch.optim.AdamW(param_groups, weight_decay=weight_decay)
        self.state = TrainerState()

    def load_state(self, checkpoint: dict) -> None:
        """Resume: optimiser state, completed epochs and the loss history."""
        self.optimizer.load_state_dict(checkpoint["optimizer"])
        self.state = TrainerState(int(checkpoint["epoch"]), list(checkpoint.get("history", [])))

    def _set_lr(self, epoch: int) -> None:
        f = lr_factor(epoch, self.decay_epochs, self.decay_factor)
        for g in self.optimizer.param_groups:
            g["lr"] = g["initial_lr"] * f

    def _params(self) -> list[torch.Tensor]:
        return [p for g in self.optimizer.param_groups for p in g["params"]]

    def run_epoch(self, epoch: int) -> dict[str, float]:
        from tqdm import tqdm

        rng = np.random.default_rng([self.seed, epoch])
        torch.manual_seed(self.seed + epoch)
        self._set_lr(epoch)
        for m in getattr(self.actor, "modules", list)():
            m.train()
        totals: dict[str, float] = {}
        bar = tqdm(
            range(self.iters_per_epoch),
            desc=f"epoch {epoch + 1}/{self.epochs}",
            disable=not self.progress,
            leave=False,
        )
        for _ in bar:
            batch = self.sampler.batch(rng, self.batch_size)
            loss, stats = self.actor(batch)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"epoch {epoch + 1}: loss is {float(loss)}")
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if self.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(self._params(), self.grad_clip)
            self.optimizer.step()
            for k, v in stats.items():
                totals[k] = totals.get(k, 0.0) + v
            bar.set_postfix(loss=f"{stats['loss']:.4f}")
        for m in getattr(self.actor, "modules", list)():
            m.eval()
        return {k: v / self.iters_per_epoch for k, v in totals.items()}

    def fit(self) -> TrainerState:
        for epoch in range(self.state.epoch, self.epochs):
            stats = self.run_epoch(epoch)
            stats["lr"] = self.optimizer.param_groups[0]["lr"]
            self.state.history.append(stats)
            self.state.epoch = epoch + 1
            log.info(
                "epoch %d/%d: %s", epoch + 1, self.epochs, ", ".join(f"{k} {v:.5g}" for k, v in stats.items())
            )
            if self.checkpoint_path is not None and self.make_checkpoint is not None:
                save_atomic(self.make_checkpoint(self.state), self.checkpoint_path)
        return self.state
