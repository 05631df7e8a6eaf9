"""The scenario library (registered in :mod:`flight_sim.scene.scenarios`).

Every scenario starts the vehicle ``BEHIND_M`` behind the target's start (along its initial heading) at
``ALTITUDE_M`` (a person: ``PERSON_BEHIND_M`` at ``PERSON_ALTITUDE_M``), yawed along the target's
heading, with the gimbal pitched to look at the target.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from flight_sim.scene.scenarios import (
    CameraSpec,
    GimbalShakeSpec,
    LightingSpec,
    OccluderSpec,
    Scenario,
    WindSpec,
)
from flight_sim.scene.targets import TargetPath, TargetSpec

ALTITUDE_M = 25.0
BEHIND_M = 20.0
RED = (40, 40, 200)
#: a person is filmed closer, steeper and with a longer lens than a car: from 20 m behind at 25 m
#: through the 80 deg lens a walker is a 7 x 17 px box; 8 m behind at 15 m (62 deg down) through a
#: 50 deg lens about 25 x 49 px, about as large as the car from 20 m / 25 m. The steep view matters
#: as much as the size: seen from 10 m / 10 m (24 x 63 px, mostly legs and torso) the default tracker
#: drifts off the walker within 0.2 s, from 8 m / 15 m it holds it at IoU 0.7-0.97
PERSON_BEHIND_M = 8.0
PERSON_ALTITUDE_M = 15.0
PERSON_HFOV_DEG = 50.0


def _follow(
    id: str,
    description: str,
    target: TargetSpec,
    seed: int,
    duration_s: float = 60.0,
    behind_m: float = BEHIND_M,
    altitude_m: float = ALTITUDE_M,
    **kw,
) -> Scenario:
    path = target.path
    if path.type == "waypoints":
        p0 = np.asarray(path.points_ne_m[0], dtype=float)
        d = np.asarray(path.points_ne_m[1], dtype=float) - p0
        heading = math.atan2(d[1], d[0])
    else:
        p0 = np.asarray(path.start_ne_m, dtype=float)
        heading = math.radians(path.heading_deg)
    start = p0 - behind_m * np.array([math.cos(heading), math.sin(heading)])
    pitch = -math.degrees(math.atan2(altitude_m, behind_m))
    return Scenario(
        id=id,
        description=description,
        seed=seed,
        duration_s=duration_s,
        vehicle_start_ned_m=(float(start[0]), float(start[1]), -altitude_m),
        vehicle_start_yaw_deg=math.degrees(heading),
        gimbal_start_pitch_deg=round(pitch, 3),
        target=target,
        **kw,
    )


def _car(color_bgr: tuple[int, int, int], path: TargetPath) -> TargetSpec:
    """A car (the default car size) of ``color_bgr`` on ``path``."""
    return TargetSpec(kind="car", color_bgr=color_bgr, path=path)


#: the country road every straight-road scenario drives: 600 m due north at 8 m/s
ROAD = TargetPath(type="straight", length_m=600.0, speed_m_s=8.0)

FOLLOW_CAR = _follow("follow-car-v0", "a car on a straight country road at 8 m/s", _car(RED, ROAD), seed=1)

# The same road on a gusty day: 4 m/s of crosswind gusting by 1.5 m/s (1 sigma), and a light
# two-axis gimbal that leaves 0.75 deg RMS of the airframe's shake at about 5 Hz. Field footage
# looks like this; v0 is the ideal, perfectly stabilised case.
FOLLOW_CAR_V1 = dataclasses.replace(
    FOLLOW_CAR,
    id="follow-car-v1",
    description="a car on a straight country road at 8 m/s, gusty crosswind, 0.75 deg RMS gimbal shake",
    wind=WindSpec(mean_ne_m_s=(0.0, 4.0), gust_std_m_s=1.5),
    gimbal_shake=GimbalShakeSpec(rms_deg=0.75, freq_hz=5.0, damping=0.3),
)

FOLLOW_CAR_SCURVE = _follow(
    "follow-car-scurve-v0",
    "a car on an S-curve road (15 m amplitude, 120 m wavelength) at 8 m/s",
    _car((200, 120, 30), dataclasses.replace(ROAD, type="scurve", amplitude_m=15.0, wavelength_m=120.0)),
    seed=2,
)

FOLLOW_CAR_UTURN = _follow(
    "follow-car-uturn-v0",
    "a car drives 150 m out, makes a tight U-turn (10 m radius) and comes back",
    _car(
        (230, 230, 235),
        TargetPath(type="uturn", length_m=150.0, turn_radius_m=10.0, speed_m_s=7.0, heading_deg=30.0),
    ),
    seed=3,
)

FOLLOW_CAR_STOPGO = _follow(
    "follow-car-stopgo-v0",
    "stop-and-go traffic: drives 6 s, stops 3 s, pulls away hard (4.5 m/s^2) to 10 m/s",
    _car(
        (30, 160, 230),
        dataclasses.replace(
            ROAD,
            speed_m_s=10.0,
            accel_m_s2=4.5,
            decel_m_s2=6.0,
            stop_every_s=6.0,
            stop_duration_s=3.0,
            heading_deg=-60.0,
        ),
    ),
    seed=4,
)

FOLLOW_PERSON = _follow(
    "follow-person-v0",
    "a person walking at 1.4 m/s along footpaths with right-angle corners",
    TargetSpec(
        kind="person",
        length_m=0.35,
        width_m=0.55,
        height_m=1.75,
        color_bgr=(160, 60, 40),
        path=TargetPath(
            type="waypoints",
            points_ne_m=((0.0, 0.0), (30.0, 0.0), (30.0, 25.0), (70.0, 25.0), (70.0, -10.0)),
            speed_m_s=1.4,
            accel_m_s2=1.0,
            decel_m_s2=1.5,
            corner_radius_m=1.5,
        ),
    ),
    seed=5,
    duration_s=90.0,
)


# follow-person-v0 as a person is filmed (see PERSON_BEHIND_M): closer, steeper, a longer lens
FOLLOW_PERSON_V1 = _follow(
    "follow-person-v1",
    "a person walking at 1.4 m/s along footpaths with right-angle corners, filmed from 8 m behind at "
    "15 m through a 50 deg lens (a 25 x 49 px box)",
    FOLLOW_PERSON.target,
    seed=5,
    duration_s=90.0,
    behind_m=PERSON_BEHIND_M,
    altitude_m=PERSON_ALTITUDE_M,
    camera=CameraSpec(hfov_deg=PERSON_HFOV_DEG),
)


def _occluders() -> tuple[OccluderSpec, ...]:
    out = []
    # trees whose canopies overhang the road (heading east along east = 0..500, road on north = 0)
    for i, e in enumerate((45.0, 60.0, 120.0, 190.0, 200.0, 290.0)):
        side = 1.0 if i % 2 == 0 else -1.0
        out.append(
            OccluderSpec(
                kind="tree",
                north_m=side * 3.0,
                east_m=e,
                length_m=8.0,
                width_m=8.0,
                height_m=9.0,
                canopy_base_m=3.5,
            )
        )
    # buildings along the road
    for e, n, h in ((80.0, 11.0, 12.0), (150.0, -12.0, 18.0), (240.0, 10.0, 9.0), (330.0, -11.0, 15.0)):
        out.append(
            OccluderSpec(
                kind="building", north_m=n, east_m=e, length_m=14.0, width_m=10.0, height_m=h, yaw_deg=90.0
            )
        )
    return tuple(out)


FOLLOW_CAR_OCCLUSION = _follow(
    "follow-car-occlusion-v0",
    "a car under roadside trees and past buildings: partial and full occlusion",
    _car((60, 140, 60), dataclasses.replace(ROAD, length_m=500.0, speed_m_s=7.0, heading_deg=90.0)),
    seed=6,
    occluders=_occluders(),
)

FOLLOW_CAR_DISTRACTORS = _follow(
    "follow-car-distractors-v0",
    "a red car with look-alike red cars: one overtaking, one oncoming, one parked",
    _car(RED, dataclasses.replace(ROAD, speed_m_s=7.0)),
    seed=7,
    distractors=(
        _car((45, 35, 195), dataclasses.replace(ROAD, start_ne_m=(-30.0, -3.5), speed_m_s=11.0)),
        _car(
            (35, 45, 205),
            dataclasses.replace(ROAD, start_ne_m=(350.0, -3.5), heading_deg=180.0, speed_m_s=9.0),
        ),
        _car(
            (40, 40, 190),
            dataclasses.replace(
                ROAD, start_ne_m=(150.0, 4.5), length_m=10.0, speed_m_s=1.0, start_delay_s=300.0
            ),
        ),
    ),
)

FOLLOW_CAR_RANDOM = _follow(
    "follow-car-random-v0",
    "seeded random manoeuvres: legs, turns of 20-120 degrees, speed changes and stops",
    _car((20, 200, 220), TargetPath(type="random", speed_m_s=8.0, seed=11)),
    seed=8,
    lighting=LightingSpec(gain_variation=0.25, variation_period_s=12.0),
    camera=CameraSpec(jpeg_quality=70),
)


# --- the manoeuvre library (issue 18): scenes that differ from the ones above only where a
# manoeuvre needs it (look-alikes, trees); the routes themselves are the missions' target overrides.

FOLLOW_CAR_OVERTAKE = dataclasses.replace(
    FOLLOW_CAR_V1,
    id="follow-car-overtake-v0",
    description=(
        "the gusty road of follow-car-v1 with a red look-alike that overtakes at 13 m/s and cuts into "
        "the target's lane ahead of it, and a second one crossing the road ahead at 10 m/s"
    ),
    seed=9,
    distractors=(
        _car(
            (45, 35, 195),
            TargetPath(
                type="waypoints",
                points_ne_m=((-15.0, -3.5), (45.0, -3.5), (60.0, 0.0), (400.0, 0.0)),
                speed_m_s=13.0,
                accel_m_s2=5.0,
            ),
        ),
        _car(
            (35, 45, 205),
            TargetPath(
                type="straight", start_ne_m=(65.0, -60.0), heading_deg=90.0, length_m=200.0, speed_m_s=10.0
            ),
        ),
    ),
)


def _tree(east_m: float, north_m: float) -> OccluderSpec:
    """A roadside tree whose canopy (8 m across, from 3.5 m up) overhangs the east-west road."""
    return OccluderSpec(
        kind="tree",
        north_m=north_m,
        east_m=east_m,
        length_m=8.0,
        width_m=8.0,
        height_m=9.0,
        canopy_base_m=3.5,
    )


FOLLOW_CAR_TREES = dataclasses.replace(
    FOLLOW_CAR_OCCLUSION,
    id="follow-car-trees-v0",
    description=(
        "the green car of follow-car-occlusion under an avenue of trees early on (gusty, shaky gimbal), "
        "a green look-alike parked on the shoulder between the trees and another oncoming"
    ),
    seed=10,
    wind=FOLLOW_CAR_V1.wind,
    gimbal_shake=FOLLOW_CAR_V1.gimbal_shake,
    occluders=(_tree(25.0, 3.0), _tree(36.0, -3.0), _tree(50.0, 3.0), _tree(62.0, -3.0)),
    distractors=(
        _car(
            (55, 135, 65),
            TargetPath(
                type="straight", start_ne_m=(-4.5, 42.0), heading_deg=90.0, length_m=10.0, start_delay_s=300.0
            ),
        ),
        _car(
            (65, 145, 55),
            TargetPath(
                type="straight", start_ne_m=(3.5, 110.0), heading_deg=-90.0, length_m=300.0, speed_m_s=8.0
            ),
        ),
    ),
)


# The car stops under one wide tree for ~5 s (longer than the companion's coast limit) and drives
# on: the track is lost while the car is hidden and the target comes back into the held camera's
# view where it went under (the re-acquisition case of issue 18; no look-alike, so a re-acquired
# track is the target).
FOLLOW_CAR_CANOPY = dataclasses.replace(
    FOLLOW_CAR_OCCLUSION,
    id="follow-car-canopy-v0",
    description=(
        "the green car of follow-car-occlusion stops for 5 s under a wide tree 27 m in and drives on "
        "(gusty, shaky gimbal)"
    ),
    seed=12,
    target=_car(
        (60, 140, 60),
        dataclasses.replace(
            ROAD,
            length_m=400.0,
            speed_m_s=6.0,
            heading_deg=90.0,
            accel_m_s2=2.0,
            decel_m_s2=3.0,
            stop_every_s=5.0,
            stop_duration_s=5.0,
        ),
    ),
    wind=FOLLOW_CAR_V1.wind,
    gimbal_shake=FOLLOW_CAR_V1.gimbal_shake,
    occluders=(
        OccluderSpec(
            kind="tree",
            north_m=0.0,
            east_m=27.0,
            length_m=12.0,
            width_m=11.0,
            height_m=10.0,
            canopy_base_m=3.5,
        ),
    ),
    distractors=(),
)
