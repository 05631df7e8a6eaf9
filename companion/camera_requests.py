"""What the MAVLink camera component hands its owner and is told back: the GCS's track and stop
requests (with the command's origin, for the ACK once the outcome is known), the outcome, and the
tracking state it reports (CAMERA_TRACKING_IMAGE_STATUS). Plain records: no MAVLink here."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pvtpp.types import Box

__all__ = [
    "CommandOrigin",
    "StopRequest",
    "TrackOutcome",
    "TrackPointRequest",
    "TrackRectRequest",
    "TrackingReport",
]

#: how the owner answers a track request (see :meth:`CameraComponent.answer`)
TrackOutcome = Literal["accepted", "temporarily_rejected", "failed"]


@dataclass(frozen=True)
class CommandOrigin:
    """Who sent a command (LONG or INT), so its COMMAND_ACK can be sent once the outcome is known."""

    command: int
    system_id: int
    component_id: int


@dataclass(frozen=True)
class TrackRectRequest:
    top_x: float
    top_y: float
    bottom_x: float
    bottom_y: float
    origin: CommandOrigin | None = field(default=None, compare=False)

    def to_box(self, width_px: int, height_px: int) -> Box:
        return Box.from_corners(
            (
                self.top_x * width_px,
                self.top_y * height_px,
                self.bottom_x * width_px,
                self.bottom_y * height_px,
            )
        )


@dataclass(frozen=True)
class TrackPointRequest:
    x: float
    y: float
    radius: float  # normalised to the image width
    origin: CommandOrigin | None = field(default=None, compare=False)

    def to_box(self, width_px: int, height_px: int, min_size_px: float = 24.0) -> Box:
        r = max(self.radius * width_px, min_size_px / 2.0)
        return Box.from_center((self.x * width_px, self.y * height_px, 2 * r, 2 * r))


@dataclass(frozen=True)
class StopRequest:
    pass


@dataclass(frozen=True)
class TrackingReport:
    """What CAMERA_TRACKING_IMAGE_STATUS reports. ``status``: IDLE / ACTIVE / COASTING / ERROR."""

    status: str
    mode: str = "none"  # none / point / rectangle
    box: Box | None = None
    width_px: int = 0
    height_px: int = 0
