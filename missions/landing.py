"""The ground station's landing wait: touchdown, or one line saying why it cannot come in time.

After the land command the GCS waits for touchdown (altitude under :data:`TOUCHDOWN_ALT_M` or the
autopilot's EXTENDED_SYS_STATE ON_GROUND). The wait is bounded by the land-wait budget, but it does
not sit the budget out: once the descent rate is measured (a window of :data:`RATE_WINDOW_S`
simulated seconds, after :data:`SETTLE_S` for the vehicle to reach its land speed) it either
predicts touchdown within the budget and waits for it, or stops at once with the reason.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

TOUCHDOWN_ALT_M = 0.5
MAV_LANDED_STATE_ON_GROUND = 1
SETTLE_S = 2.0  # simulated seconds after the land command before the rate is judged
RATE_WINDOW_S = 1.0
MIN_DESCENT_M_S = 0.05  # slower than this is "not descending"


@dataclass(frozen=True)
class LandingVerdict:
    """``done``: stop waiting; ``landed``: touchdown seen; ``note``: why not (one line) or None."""

    done: bool
    landed: bool = False
    note: str | None = None


@dataclass
class LandingWatch:
    """Fed every tick of the LAND phase with the sim time and the vehicle's altitude."""

    start_t_s: float
    budget_s: float
    _samples: deque[tuple[float, float]] = field(default_factory=deque)

    def update(self, t_s: float, alt_m: float | None, landed_state: int | None) -> LandingVerdict:
        if (alt_m is not None and alt_m < TOUCHDOWN_ALT_M) or landed_state == MAV_LANDED_STATE_ON_GROUND:
            return LandingVerdict(done=True, landed=True)
        elapsed = t_s - self.start_t_s
        if elapsed > self.budget_s:
            return LandingVerdict(
                done=True,
                note=f"not landed {self.budget_s:.0f} s after the land command (altitude {_m(alt_m)})",
            )
        if alt_m is None:
            return LandingVerdict(done=False)
        self._samples.append((t_s, alt_m))
        while len(self._samples) > 2 and t_s - self._samples[1][0] >= RATE_WINDOW_S:
            self._samples.popleft()
        if elapsed < SETTLE_S or t_s - self._samples[0][0] < RATE_WINDOW_S:
            return LandingVerdict(done=False)
        t0, a0 = self._samples[0]
        rate = (a0 - alt_m) / (t_s - t0)
        if rate < MIN_DESCENT_M_S:
            return LandingVerdict(
                done=True,
                note=f"not landed: the vehicle is not descending (altitude {_m(alt_m)}, {rate:+.2f} m/s)",
            )
        needed = elapsed + (alt_m - TOUCHDOWN_ALT_M) / rate
        if needed > self.budget_s:
            return LandingVerdict(
                done=True,
                note=(
                    f"not landed: the descent from {_m(alt_m)} at {rate:.2f} m/s needs about {needed:.0f} s,"
                    f" over the {self.budget_s:.0f} s land wait (--land-wait-s)"
                ),
            )
        return LandingVerdict(done=False)


def _m(alt_m: float | None) -> str:
    return "unknown" if alt_m is None else f"{alt_m:.1f} m"
