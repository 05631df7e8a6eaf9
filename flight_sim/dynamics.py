"""Multirotor rigid-body dynamics: JSBSim stepping a project-owned quad-X with external reactions.

The airframe (``flight_sim/aircraft/pvtpp_quad/pvtpp_quad.xml``) has no propulsion model: each
physics step the four rotor thrusts (after a first-order motor lag) are written as body-frame
forces at the arm tips, and the rotors' net reaction torque as a body yaw moment. JSBSim integrates
the 6-DOF equations, ground contact (four leg contacts) and parasitic drag against the air mass,
whose velocity is the mean wind plus seeded gusts (an Ornstein-Uhlenbeck process per axis).

Everything here is a function of (initial state, the command sequence, dt, seed): no wall clock,
no unseeded randomness, so identical inputs give identical trajectories bit for bit. JSBSim keeps
the integrator state internally, so the step function is :meth:`MultirotorDynamics.step`
(state is read back as a frozen :class:`VehicleState` after every step).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flight_sim.scene.scenarios import WindSpec
from pvtpp.geo import geodetic_from_ne, ne_from_geodetic

__all__ = [
    "GRAVITY_M_S2",
    "AirframeParams",
    "HomeLocation",
    "MultirotorDynamics",
    "RotorCommand",
    "VehicleState",
    "ned_to_geodetic",
]

log = logging.getLogger(__name__)

GRAVITY_M_S2 = 9.80665
FT = 0.3048
LBF_PER_N = 1.0 / 4.4482216152605
LBFFT_PER_NM = 1.0 / 1.3558179483314
AIRCRAFT_DIR = Path(__file__).resolve().parent / "aircraft"
MODEL_NAME = "pvtpp_quad"
#: height of the CG above ground when the vehicle rests on its legs (legs at z = -0.10 m)
REST_AGL_M = 0.10


@dataclass(frozen=True)
class HomeLocation:
    """Geodetic origin of the local NED frame (PX4 SITL's default home by default)."""

    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_amsl_m: float = 488.0


@dataclass(frozen=True)
class AirframeParams:
    """Numbers the controller needs to know about the airframe (must match the XML)."""

    mass_kg: float = 1.5
    ixx_kg_m2: float = 0.029
    iyy_kg_m2: float = 0.029
    izz_kg_m2: float = 0.055
    arm_xy_m: float = 0.225 / math.sqrt(2.0)  # x and y offset of each rotor from the CG
    max_thrust_per_rotor_n: float = 8.5  # thrust/weight ~ 2.3
    motor_tau_s: float = 0.025
    yaw_torque_per_thrust_m: float = 0.016
    #: rotor layout (x forward, y right, spin: +1 = CCW seen from above, so its reaction yaws +)
    rotors: tuple[tuple[float, float, int], ...] = field(
        default=((1.0, 1.0, 1), (-1.0, -1.0, 1), (1.0, -1.0, -1), (-1.0, 1.0, -1))
    )


@dataclass(frozen=True)
class RotorCommand:
    """Commanded thrust of rotors 1..4 (PX4 quad-X order), newtons."""

    thrust_n: tuple[float, float, float, float]


@dataclass(frozen=True)
class VehicleState:
    """The vehicle's state at ``t_ns`` in the local NED frame (origin = home, on the ground)."""

    t_ns: int
    north_m: float
    east_m: float
    down_m: float
    v_north_m_s: float
    v_east_m_s: float
    v_down_m_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    roll_rate_rad_s: float
    pitch_rate_rad_s: float
    yaw_rate_rad_s: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    height_agl_m: float
    on_ground: bool
    wind_n_m_s: float = 0.0
    wind_e_m_s: float = 0.0


def ned_to_geodetic(home: HomeLocation, north_m: float, east_m: float, down_m: float):
    """Local tangent-plane NED offset to (lat_deg, lon_deg, alt_amsl_m), the inverse of the mapping used for state."""
    lat, lon = geodetic_from_ne(home.lat_deg, home.lon_deg, north_m, east_m)
    return lat, lon, home.alt_amsl_m - down_m


class MultirotorDynamics:
    """A JSBSim multirotor advanced one physics step per :meth:`step`."""

    def __init__(
        self,
        physics_hz: int,
        *,
        home: HomeLocation | None = None,
        start_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        start_yaw_deg: float = 0.0,
        wind: WindSpec | None = None,
        gust_tau_s: float = 2.0,
        seed: int = 0,
        airframe: AirframeParams | None = None,
    ) -> None:
        import jsbsim  # heavy: imported only when a simulation is built

        self.physics_hz = int(physics_hz)
        self.dt_s = 1.0 / self.physics_hz
        self.home = home or HomeLocation()
        self.airframe = airframe or AirframeParams()
        self.wind = wind or WindSpec()
        self.gust_tau_s = float(gust_tau_s)  # correlation time of the gusts
        for i, v in enumerate(start_ned_m):
            if not math.isfinite(v):
                raise ValueError(f"start_ned_m[{i}] is not finite: {v!r}")
        self._rng = np.random.default_rng(seed)
        self._gust = [0.0, 0.0, 0.0]
        self._thrust = [0.0, 0.0, 0.0, 0.0]
        self._step = 0

        fdm = jsbsim.FGFDMExec(str(AIRCRAFT_DIR.parent), None)
        fdm.set_debug_level(0)
        fdm.set_aircraft_path("aircraft")
        fdm.set_engine_path("aircraft")
        fdm.set_systems_path("aircraft")
        if not fdm.load_model(MODEL_NAME):
            raise RuntimeError(f"JSBSim could not load {AIRCRAFT_DIR / MODEL_NAME / (MODEL_NAME + '.xml')}")
        fdm.set_dt(self.dt_s)
        north, east, down = (float(v) for v in start_ned_m)
        lat, lon, _ = ned_to_geodetic(self.home, north, east, 0.0)
        agl = max(REST_AGL_M, -down + REST_AGL_M) if down < -0.5 else REST_AGL_M - 0.002
        fdm["ic/lat-geod-deg"] = lat
        fdm["ic/long-gc-deg"] = lon
        fdm["ic/terrain-elevation-ft"] = self.home.alt_amsl_m / FT
        fdm["ic/h-agl-ft"] = agl / FT
        fdm["ic/psi-true-deg"] = float(start_yaw_deg)
        fdm["ic/theta-deg"] = 0.0
        fdm["ic/phi-deg"] = 0.0
        for k in ("ic/u-fps", "ic/v-fps", "ic/w-fps", "ic/p-rad_sec", "ic/q-rad_sec", "ic/r-rad_sec"):
            fdm[k] = 0.0
        self._apply_wind(fdm)
        if not fdm.run_ic():
            raise RuntimeError("JSBSim rejected the initial conditions")
        self._fdm = fdm
        pm = fdm.get_property_manager()
        node = pm.get_node
        self._n_rotor = [node(f"external_reactions/rotor{i}/magnitude", True) for i in range(1, 5)]
        self._n_yaw = node("external_reactions/yaw/magnitude-lbsft", True)
        self._n_wind = [
            node("atmosphere/wind-north-fps", True),
            node("atmosphere/wind-east-fps", True),
            node("atmosphere/wind-down-fps", True),
        ]
        names = [
            "position/lat-geod-rad",
            "position/long-gc-rad",
            "position/h-sl-ft",
            "position/h-agl-ft",
            "velocities/v-north-fps",
            "velocities/v-east-fps",
            "velocities/v-down-fps",
            "attitude/phi-rad",
            "attitude/theta-rad",
            "attitude/psi-rad",
            "velocities/p-rad_sec",
            "velocities/q-rad_sec",
            "velocities/r-rad_sec",
        ]
        self._n_state = [node(n) for n in names]
        if any(n is None for n in self._n_state):
            raise RuntimeError(
                "JSBSim property missing: " + ", ".join(n for n, x in zip(names, self._n_state) if x is None)
            )
        if down < -0.5:  # airborne start: rotors already at hover thrust
            self._thrust = [self.hover_thrust_per_rotor_n] * 4
        self._state = self._read_state()

    # ------------------------------------------------------------------ properties
    @property
    def hover_thrust_per_rotor_n(self) -> float:
        return self.airframe.mass_kg * GRAVITY_M_S2 / 4.0

    @property
    def state(self) -> VehicleState:
        return self._state

    @property
    def step_index(self) -> int:
        return self._step

    @property
    def rotor_thrust_n(self) -> tuple[float, ...]:
        return tuple(self._thrust)

    # ------------------------------------------------------------------ stepping
    def _apply_wind(self, fdm) -> None:
        n = self.wind.mean_ne_m_s[0] + self._gust[0]
        e = self.wind.mean_ne_m_s[1] + self._gust[1]
        d = self._gust[2] * 0.3
        fdm["atmosphere/wind-north-fps"] = n / FT
        fdm["atmosphere/wind-east-fps"] = e / FT
        fdm["atmosphere/wind-down-fps"] = d / FT

    def step(self, command: RotorCommand) -> VehicleState:
        """Advance one physics step under ``command`` and return the new state."""
        af = self.airframe
        dt = self.dt_s
        alpha = dt / (af.motor_tau_s + dt)
        tmax = af.max_thrust_per_rotor_n
        yaw_nm = 0.0
        for i, cmd in enumerate(command.thrust_n):
            if not math.isfinite(cmd):
                raise ValueError(f"rotor {i + 1} thrust command is not finite: {cmd!r}")
            c = min(max(cmd, 0.0), tmax)
            t = self._thrust[i] + alpha * (c - self._thrust[i])
            self._thrust[i] = t
            self._n_rotor[i].set_double_value(t * LBF_PER_N)
            yaw_nm += af.rotors[i][2] * af.yaw_torque_per_thrust_m * t
        # JSBSim's yaw moment about body z (down): positive = nose right
        self._n_yaw.set_double_value(yaw_nm * LBFFT_PER_NM)
        if self.wind.gust_std_m_s > 0.0:
            tau = self.gust_tau_s
            k = math.sqrt(2.0 * dt / tau) * self.wind.gust_std_m_s
            noise = self._rng.standard_normal(3)
            for a in range(3):
                self._gust[a] += -self._gust[a] * dt / tau + k * float(noise[a])
        w = self.wind.mean_ne_m_s
        self._n_wind[0].set_double_value((w[0] + self._gust[0]) / FT)
        self._n_wind[1].set_double_value((w[1] + self._gust[1]) / FT)
        self._n_wind[2].set_double_value(self._gust[2] * 0.3 / FT)
        self._fdm.run()
        self._step += 1
        self._state = self._read_state()
        return self._state

    def _read_state(self) -> VehicleState:
        v = [n.get_double_value() for n in self._n_state]
        lat = math.degrees(v[0])
        lon = math.degrees(v[1])
        north, east = ne_from_geodetic(lat, lon, self.home.lat_deg, self.home.lon_deg)
        alt = v[2] * FT
        agl = v[3] * FT
        yaw = math.atan2(math.sin(v[9]), math.cos(v[9]))
        t_ns = self._step * 1_000_000_000 // self.physics_hz
        on_ground = agl < REST_AGL_M + 0.05 and abs(v[6] * FT) < 0.5
        w = self.wind.mean_ne_m_s
        return VehicleState(
            t_ns=t_ns,
            north_m=north,
            east_m=east,
            down_m=self.home.alt_amsl_m - alt + REST_AGL_M,
            v_north_m_s=v[4] * FT,
            v_east_m_s=v[5] * FT,
            v_down_m_s=v[6] * FT,
            roll_rad=v[7],
            pitch_rad=v[8],
            yaw_rad=yaw,
            roll_rate_rad_s=v[10],
            pitch_rate_rad_s=v[11],
            yaw_rate_rad_s=v[12],
            lat_deg=lat,
            lon_deg=lon,
            alt_amsl_m=alt - REST_AGL_M,
            height_agl_m=agl - REST_AGL_M,
            on_ground=on_ground,
            wind_n_m_s=w[0] + self._gust[0],
            wind_e_m_s=w[1] + self._gust[1],
        )
