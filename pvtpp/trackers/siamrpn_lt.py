"""``siamrpn-tiny-lt-v1``: the default tiny SiamRPN++ with long-term re-detection and distractor awareness.

The same network and shipped weights as ``siamrpn-tiny-v1``; what differs is where it searches and
which peak it takes (:mod:`pvtpp.trackers.search`): after an unsure frame it searches a wide region
(pysot's ``SiamRPNLTTracker``), and a peak on a remembered look-alike's predicted position loses
to the target's. Its settings are a :class:`~pvtpp.trackers.search.SearchConfig` (a mission's
``tracker: {config: ...}``, the companion's ``tracking.tracker_config``, ``--tracker-config``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from pvtpp.trackers.search import SearchConfig
from pvtpp.trackers.siamrpn import DEFAULT_TINY_WEIGHTS, SiamRPNTracker, load_project_model

__all__ = ["LongTermConfig", "SiamRPNLongTermTracker"]


@dataclass(frozen=True)
class LongTermConfig(SearchConfig):
    """:class:`SearchConfig` with both behaviours on by default: pysot's wide search, thresholds for
    the tiny network's scores (about 0.95-1.0 on a tracked car, below 0.01 once it lost it)."""

    long_term: bool = True
    distractor_aware: bool = True


class SiamRPNLongTermTracker(SiamRPNTracker):
    """The tiny tracker with a :class:`LongTermConfig`; without a checkpoint it loads
    ``default_weights`` (v1's network; a subclass may ship others)."""

    default_weights: ClassVar[Path] = DEFAULT_TINY_WEIGHTS
    name: ClassVar[str] = "siamrpn-tiny-lt"
    config_class: ClassVar[type] = LongTermConfig

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        config: SearchConfig | None = None,
        num_threads: int | None = 1,
    ) -> None:
        super().__init__(
            load_project_model(checkpoint or self.default_weights),
            num_threads=num_threads,
            search=config or self.config_class(),
        )

    @classmethod
    def from_checkpoint(cls, checkpoint: str | Path, **kw: object) -> SiamRPNLongTermTracker:
        return cls(checkpoint, **kw)  # type: ignore[arg-type]
