"""One tracker result as the companion sees it: :class:`Observation`, and whether it is usable.

:func:`unusable` is the rule :class:`~companion.pipeline.TrackingPipeline` judges each result by
(the reasons the flight log's ``reason`` carries); both names are re-exported by
:mod:`companion.pipeline`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pvtpp.types import Box, TrackerOutput

__all__ = ["Observation", "PipelineStats", "unusable"]


@dataclass(frozen=True)
class Observation:
    """One tracker result, available to the controller from ``t_done_s`` on.

    ``valid`` is False when the tracker raised, returned a non-finite or empty box, a score below
    the threshold, or a box outside the image; ``reason`` says which. Invalid observations are
    never fed to the predictor.
    """

    frame_index: int
    t_capture_s: float
    t_start_s: float
    t_done_s: float
    output: TrackerOutput | None
    valid: bool
    reason: str = ""
    predictor_latency_s: float = 0.0  # emulated predictor cost included in t_done_s

    @property
    def box(self) -> Box | None:
        return self.output.box if self.output is not None else None


@dataclass
class PipelineStats:
    frames_in: int = 0
    processed: int = 0
    dropped_stale: int = 0
    invalid: dict[str, int] = field(default_factory=dict)
    prediction_failures: int = 0
    #: search centres given to the tracker, and hints refused because they lay outside the frame
    hints_used: int = 0
    hints_off_frame: int = 0


def unusable(
    output: TrackerOutput | None, error: str, min_score: float, image_hw: tuple[int, int] | None
) -> str:
    """Why a tracker result cannot be used ("" when it can): the tracker failed (``error``), its box
    or score is not finite, the box is empty, the score is below ``min_score``, or the box lies
    outside the ``image_hw`` (height, width) image."""
    if output is None:
        return error or "no_output"
    box, score = output.box, output.score
    if not box.is_finite() or not math.isfinite(score):
        return "non_finite"
    if not box.is_valid():
        return "empty_box"
    if score < min_score:
        return "low_score"
    if image_hw is not None:
        h, w = image_hw
        if box.clipped(w, h).area_px2 <= 0.0:
            return "out_of_view"
    return ""
