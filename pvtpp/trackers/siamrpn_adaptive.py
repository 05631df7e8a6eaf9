"""``siamrpn-tiny-adaptive-v1``: the default tiny SiamRPN++ whose exemplar follows the target's look.

The same network and shipped weights as ``siamrpn-tiny-v1`` and pysot's plain search; what differs is
the exemplar: after ``frames`` consecutive frames scoring at least ``min_score`` its neck features
are blended with those of a crop at the tracked box (``(1 - rate) * old + rate * new``,
:class:`pvtpp.trackers.search.TemplateUpdate`). A car seen from
behind at the start of a flight shows its side in a turn; with the init frame's exemplar the
network's score falls through the turn and a look-alike or the background can take the track
(docs/missions.md, "Template update"). Its settings are a :class:`AdaptiveConfig` (a mission's
``tracker: {config: ...}``, the companion's ``tracking.tracker_config``, ``--tracker-config``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from pvtpp.trackers.search import ADAPTIVE_UPDATE, SearchConfig, TemplateUpdate
from pvtpp.trackers.siamrpn_lt import SiamRPNLongTermTracker

__all__ = ["AdaptiveConfig", "SiamRPNAdaptiveTracker"]


@dataclass(frozen=True)
class AdaptiveConfig(SearchConfig):
    """:class:`SearchConfig` with the template update on (a tenth of a new exemplar after ten
    frames scoring 0.95 or more: the tiny network scores a tracked car 0.95-1.0)."""

    template_update: TemplateUpdate = ADAPTIVE_UPDATE


class SiamRPNAdaptiveTracker(SiamRPNLongTermTracker):
    """The tiny tracker with an :class:`AdaptiveConfig` (pysot's plain search, the exemplar updated)."""

    name: ClassVar[str] = "siamrpn-tiny-adaptive"
    config_class: ClassVar[type] = AdaptiveConfig
