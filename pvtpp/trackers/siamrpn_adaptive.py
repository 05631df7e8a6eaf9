"""``siamrpn-tiny-adaptive-v1``: the default tiny SiamRPN++ whose exemplar follows the target's look.

The same network and shipped weights as ``siamrpn-tiny-v1`` and pysot's plain search; what differs is
the exemplar: after ``frames`` consecutive frames scoring at least ``min_score`` its neck features
are blended with those of a crop at the tracked box (``(1 - rate) * old + rate * new``,
:class:`pvtpp.trackers.search.TemplateUpdate`). A car seen from
behind at the start of a flight shows its side in a turn; with the init frame's exemplar the
network's score falls through the turn and a look-alike or the background can take the track
(docs/missions.md, "Template update"). Its settings are a :class:`AdaptiveConfig` (a mission's
``tracker: {config: ...}``, the companion's ``tracking.tracker_config``, ``--tracker-config``).

``siamrpn-tiny-adaptive-v2`` is the same tracker on ``siamrpn-tiny-v2``'s weights (fine-tuned on the
simulator's renders of turning cars and of walking and running persons): v1's network scores a
person 0.02-0.06, below the companion's ``tracking.min_score``, so the person missions fly v2
(docs/missions.md, "Small targets").
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from pvtpp.trackers.search import ADAPTIVE_UPDATE, SearchConfig, TemplateUpdate
from pvtpp.trackers.siamrpn_lt import SiamRPNLongTermTracker
from pvtpp.trackers.siamrpn_tiny_v2 import TINY_V2_WEIGHTS

__all__ = ["AdaptiveConfig", "SiamRPNAdaptiveTracker", "SiamRPNAdaptiveV2Tracker"]


@dataclass(frozen=True)
class AdaptiveConfig(SearchConfig):
    """:class:`SearchConfig` with the template update on (a tenth of a new exemplar after five
    frames scoring 0.95 or more: the tiny network scores a tracked car 0.95-1.0)."""

    template_update: TemplateUpdate = ADAPTIVE_UPDATE


class SiamRPNAdaptiveTracker(SiamRPNLongTermTracker):
    """The tiny tracker with an :class:`AdaptiveConfig` (pysot's plain search, the exemplar updated)."""

    name: ClassVar[str] = "siamrpn-tiny-adaptive"
    config_class: ClassVar[type] = AdaptiveConfig


class SiamRPNAdaptiveV2Tracker(SiamRPNAdaptiveTracker):
    """:class:`SiamRPNAdaptiveTracker` on ``siamrpn-tiny-v2``'s weights (cars and persons)."""

    default_weights: ClassVar[Path] = TINY_V2_WEIGHTS
