"""``siamrpn-tiny-v2``: the tiny SiamRPN++ fine-tuned on the simulator's rendered flights.

The network, tracking procedure and hyper-parameters of ``siamrpn-tiny-v1``; only the weights
differ (``weights/siamrpn_tiny_v2.pt``, fine-tuned from v1's on ``flight-sim dataset --routes
random-turns --targets car,person`` renders mixed with the synthetic pairs; its train config is in
the checkpoint, the command in ``docs/trackers.md``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pvtpp.trackers.siamrpn import SiamRPNTracker

__all__ = ["TINY_V2_WEIGHTS", "tiny_v2"]

TINY_V2_WEIGHTS = Path(__file__).resolve().parent / "weights" / "siamrpn_tiny_v2.pt"


def tiny_v2(checkpoint: str | Path | None = None, num_threads: int | None = 1, **kw: Any) -> SiamRPNTracker:
    """The v2 tracker; ``checkpoint`` defaults to the shipped v2 weights (single-threaded as v1)."""
    return SiamRPNTracker.tiny(checkpoint or TINY_V2_WEIGHTS, num_threads=num_threads, **kw)
