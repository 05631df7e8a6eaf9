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
    commands_logged: int = 0  # command records written to the flight log
    log_errors: int = 0
    link_loss_holds: int = 0  # holds sent when the autopilot's heartbeat was lost
    frame_timeouts: int = 0  # times the frame watchdog fired while following
    reacquisitions: int = 0  # tracks restarted on the last good box when frames came back
    target_reacquisitions: int = 0  # lost targets re-acquired by re-detection (companion.reacquire)
    source_failures: int = 0  # times the camera failed (each then reopened or fatal)
    coast_slews: int = 0  # control periods the gimbal slewed on the world-frame target while coasting
    search_steers: int = 0  # control periods steered onto the predicted target while searching after LOST
