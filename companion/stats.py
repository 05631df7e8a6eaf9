"""The companion's counters: what it sent, what it suppressed and why, what it logged."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CompanionStats"]


@dataclass
class CompanionStats:
    steps: int = 0
    velocity_sent: int = 0
    gimbal_sent: int = 0
    follow_target_sent: int = 0
    suppressed_no_heartbeat: int = 0
    suppressed_non_finite: int = 0
    geofence_breaches: int = 0
    track_requests: int = 0
    stop_requests: int = 0
    records: int = 0
    log_errors: int = 0
