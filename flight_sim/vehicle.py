"""The simulated vehicle: dynamics + autopilot + gimbal advanced together one physics step at a time."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from flight_sim.autopilot import Autopilot, AutopilotLimits
from flight_sim.dynamics import HomeLocation, MultirotorDynamics, VehicleState
from flight_sim.gimbal import Gimbal, GimbalLimits, GimbalShake
from flight_sim.numeric import wrap_180_deg
from flight_sim.scene.scenarios import GimbalShakeSpec, WindSpec
from flight_sim.timebase import Timebase

__all__ = ["CameraMount", "SimVehicle", "VehicleConfig"]


@dataclass(frozen=True)
class VehicleConfig:
    """The simulated vehicle; wind and gimbal shake are the scenario's own specs (``rms_deg`` 0 = none)."""

    autopilot: str = "px4"
    home: HomeLocation = field(default_factory=HomeLocation)
    start_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_yaw_deg: float = 0.0
    wind: WindSpec = field(default_factory=WindSpec)
    seed: int = 0
    limits: AutopilotLimits = field(default_factory=AutopilotLimits)
    gimbal: GimbalLimits = field(default_factory=GimbalLimits)
    gimbal_start_pitch_deg: float = -30.0
    gimbal_shake: GimbalShakeSpec = field(default_factory=GimbalShakeSpec)


@dataclass(frozen=True)
class CameraMount:
    """Where the camera looks at one instant (earth frame, NED, degrees), plus what the header needs."""

    north_m: float
    east_m: float
    down_m: float
    roll_deg: float
    pitch_deg: float
    yaw_deg: float


class SimVehicle:
    def __init__(self, timebase: Timebase, config: VehicleConfig | None = None) -> None:
        cfg = config or VehicleConfig()
        self.config = cfg
        self.timebase = timebase
        self.dynamics = MultirotorDynamics(
            timebase.physics_hz,
            home=cfg.home,
            start_ned_m=cfg.start_ned_m,
            start_yaw_deg=cfg.start_yaw_deg,
            wind=cfg.wind,
            seed=cfg.seed,
        )
        self.autopilot = Autopilot(cfg.autopilot, limits=cfg.limits, home_ned_m=(0.0, 0.0, 0.0))
        gs = cfg.gimbal_shake
        shake = GimbalShake(gs.rms_deg, gs.freq_hz, gs.damping, seed=cfg.seed) if gs.rms_deg > 0 else None
        self.gimbal = Gimbal(cfg.gimbal, pitch_deg=cfg.gimbal_start_pitch_deg, shake=shake)
        if cfg.start_ned_m[2] < -0.5:
            self.autopilot.start_airborne(self.dynamics.state)
        self._command = self.autopilot.update(self.dynamics.state)

    @property
    def state(self) -> VehicleState:
        return self.dynamics.state

    @property
    def step_index(self) -> int:
        return self.dynamics.step_index

    def step(self) -> VehicleState:
        """One physics step: rotors under the last command, then gimbal, then the next control output."""
        state = self.dynamics.step(self._command)
        self.gimbal.step(self.timebase.dt_s, math.degrees(state.yaw_rad))
        self._command = self.autopilot.update(state)
        return state

    def camera_mount(self, offset_down_m: float = 0.08) -> CameraMount:
        s = self.state
        g = self.gimbal
        yaw = wrap_180_deg(math.degrees(s.yaw_rad) + g.actual_yaw_deg)
        return CameraMount(s.north_m, s.east_m, s.down_m + offset_down_m, 0.0, g.actual_pitch_deg, yaw)
