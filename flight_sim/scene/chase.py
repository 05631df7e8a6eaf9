"""A scripted camera that chases the target (for ``flight-sim render`` and dataset export, not the autopilot).

The camera flies ``behind_m`` behind where the target was ``lag_s`` ago (along its heading smoothed over
``smooth_s``), at ``altitude_m``, and points at the target with a seeded, slowly wandering pointing error
of about ``jitter_deg`` so that the target moves about the image as it would under a real gimbal loop.
The pose is a pure function of time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flight_sim.scene.camera import CameraPose, look_at
from flight_sim.scene.world import World
from pvtpp.fieldchecks import require_finite, require_non_negative, require_positive

__all__ = ["ChaseCamera", "ChaseSpec"]


@dataclass(frozen=True)
class ChaseSpec:
    behind_m: float = 20.0
    altitude_m: float = 25.0
    lateral_m: float = 0.0
    lag_s: float = 0.5
    smooth_s: float = 2.0
    jitter_deg: float = 1.5
    jitter_period_s: float = 6.0
    seed: int = 0

    def __post_init__(self) -> None:
        require_finite(self, "behind_m", "lateral_m", "jitter_deg")
        require_positive(self, "altitude_m", "jitter_period_s")
        require_non_negative(self, "lag_s", "smooth_s")


class ChaseCamera:
    """``pose(t_s)`` of a camera chasing the world's target."""

    def __init__(self, world: World, spec: ChaseSpec | None = None) -> None:
        self.world = world
        self.spec = spec or ChaseSpec(seed=world.seed)
        rng = np.random.default_rng([self.spec.seed, 0xC4A5E])
        self._phase = rng.uniform(0, 2 * math.pi, size=4)
        self._ratio = rng.uniform(1.3, 2.2, size=2)

    def pose(self, t_s: float) -> CameraPose:
        sp = self.spec
        traj = self.world.target
        t_ref = t_s - sp.lag_s
        ks = np.linspace(0.0, sp.smooth_s, 5)
        hs = np.radians([traj.state(t_ref - k).heading_deg for k in ks])
        d = np.array([np.cos(hs).sum(), np.sin(hs).sum()])
        d /= max(float(np.hypot(*d)), 1e-9)
        right = np.array([-d[1], d[0]])
        ref = traj.state(t_ref)
        ne = np.array([ref.north_m, ref.east_m]) - d * sp.behind_m + right * sp.lateral_m
        now = traj.state(t_s)
        aim = look_at((ne[0], ne[1], -sp.altitude_m), (now.north_m, now.east_m, now.down_m - 0.7))
        w = 2 * math.pi / sp.jitter_period_s
        p = self._phase
        dyaw = sp.jitter_deg * (
            0.7 * math.sin(w * t_s + p[0]) + 0.3 * math.sin(self._ratio[0] * w * t_s + p[1])
        )
        dpitch = sp.jitter_deg * (
            0.7 * math.sin(0.8 * w * t_s + p[2]) + 0.3 * math.sin(self._ratio[1] * w * t_s + p[3])
        )
        return CameraPose(
            aim.north_m,
            aim.east_m,
            aim.down_m,
            0.0,
            max(-90.0, min(0.0, aim.pitch_deg + dpitch)),
            aim.yaw_deg + dyaw,
        )
