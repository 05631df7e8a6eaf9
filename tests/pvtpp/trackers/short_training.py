"""The tracker-training tests' run: a few steps on small generated sequences."""

from __future__ import annotations

from typing import Any

from pvtpp.data.aerial import AerialConfig
from pvtpp.trackers.training import TrackerTrainConfig

__all__ = ["short_training"]


def short_training(steps: int, n_frames: int, n_distractors: int, **options: Any) -> TrackerTrainConfig:
    """``steps`` steps on 320 x 240 sequences of ``n_frames`` frames, one warm-up step and a pool
    never refreshed (``options``: the rest of the config, what the test is about)."""
    sequences = AerialConfig(width_px=320, height_px=240, n_frames=n_frames, n_distractors=n_distractors)
    return TrackerTrainConfig(steps=steps, refresh_every=100, warmup_steps=1, sequences=sequences, **options)
