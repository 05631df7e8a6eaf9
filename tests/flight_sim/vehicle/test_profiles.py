"""The autopilot profiles as objects: each one's data is consistent and its methods decode like the stack."""

import dataclasses
import math

import pytest

from flight_sim.autopilot import AutopilotLimits
from flight_sim.profiles import ARDUPILOT, PX4, FlightMode, LimitParam, profile

PROFILES = [PX4, ARDUPILOT]


@pytest.mark.parametrize("prof", PROFILES, ids=lambda p: p.name)
def test_every_profile_is_consistent(prof):
    assert profile(prof.name) is prof
    names = [p.name for p in prof.params]
    assert len(names) == len(set(names)) and all(len(n) <= 16 for n in names)  # PARAM_VALUE.param_id
    fields = {f.name for f in dataclasses.fields(AutopilotLimits)}
    for p in prof.params:
        if isinstance(p, LimitParam):
            assert p.limit in fields and p.lo_wire < p.hi_wire
            default = getattr(AutopilotLimits(), p.limit)
            value = (default if p.index is None else default[p.index]) * p.scale
            assert p.lo_wire <= value <= p.hi_wire, (p.name, value)  # the defaults are settable values
    for mode, custom in prof.modes.items():
        decoded = prof.mode_for(custom)
        assert decoded is mode or (prof is ARDUPILOT and mode is FlightMode.TAKEOFF)  # takeoff is in GUIDED
    with pytest.raises(ValueError, match="unknown autopilot profile"):
        profile("paparazzi")


def test_set_mode_decoding():
    nan = math.nan
    assert PX4.custom_mode_from_command([1, 6, 0]) == PX4.custom_mode(FlightMode.OFFBOARD)
    assert PX4.custom_mode_from_command([1, 4, nan]) == PX4.custom_mode(FlightMode.HOLD)  # AUTO = LOITER
    assert PX4.custom_mode_from_command([1, 4, 8]) == PX4.custom_mode(FlightMode.FOLLOW)
    assert ARDUPILOT.custom_mode_from_command([1, 17, 0]) == ARDUPILOT.custom_mode(FlightMode.BRAKE)
    for prof, params in ((PX4, [1, 4.5, 0]), (PX4, [1, nan, 0]), (ARDUPILOT, [1, 4.5, 0])):
        with pytest.raises(ValueError, match="DO_SET_MODE"):
            prof.custom_mode_from_command(params)


def test_follow_geometry():
    target, vel, vehicle = (10.0, 0.0, 0.0), (3.0, 0.0, 0.0), (0.0, 5.0)
    # PX4: FLW_TGT_DST behind the target's motion, FLW_TGT_HT above it
    assert PX4.follow_position(target, vel, vehicle, 8.0, 6.0, (0.0, 0.0, 0.0)) == (2.0, 0.0, -6.0)
    # ... or, for a target standing still, on the line from it to the vehicle
    n, e, d = PX4.follow_position(target, (0.0, 0.0, 0.0), (10.0, 5.0), 8.0, 6.0, (0.0, 0.0, 0.0))
    assert (n, e, d) == (10.0, 8.0, -6.0)
    # ArduPilot: the offset found when FOLLOW starts (unless FOLL_OFS_* is set), kept
    off = ARDUPILOT.follow_offset_at_start((0.0, 0.0, 0.0), (-20.0, 0.0, -25.0), (0.0, 0.0, 0.0))
    assert off == (-20.0, 0.0, -25.0)
    assert ARDUPILOT.follow_offset_at_start((1.0, 2.0, 3.0), (-20.0, 0.0, -25.0), (0.0, 0.0, 0.0)) == (
        1.0,
        2.0,
        3.0,
    )
    assert ARDUPILOT.follow_position(target, vel, vehicle, 8.0, 6.0, off) == (-10.0, 0.0, -25.0)
    assert PX4.follow_offset_at_start((1.0, 2.0, 3.0), (9.0, 9.0, 9.0), (0.0, 0.0, 0.0)) == (1.0, 2.0, 3.0)


def test_parameters_bind_to_where_the_values_live():
    import struct

    from flight_sim.autopilot import Autopilot
    from flight_sim.mavlink.follow import FollowTargetInput
    from flight_sim.mavlink.params import ParamTable

    ap, follow = Autopilot("ardupilot"), FollowTargetInput()
    t = ParamTable(ap, follow)
    assert t.names == [p.name for p in ARDUPILOT.params]
    speed = t.params["WPNAV_SPEED"]
    assert t.wire_value(speed) == 1200.0  # cm/s
    speed.set(500.0)
    assert ap.limits.max_speed_xy_m_s == 5.0
    t.params["FOLL_OFS_Y"].set(-3.0)
    assert ap.limits.follow_offset_ned_m == (0.0, -3.0, 0.0)
    t.params["FOLL_SYSID"].set(7.0)
    assert follow.sysid == 7 and t.wire_value(t.params["SYSID_THISMAV"]) == 1.0  # C cast
    assert t.params["GUID_TIMEOUT"].set is None and t.wire_value(t.params["GUID_TIMEOUT"]) == 3.0

    px4 = ParamTable(Autopilot("px4"), FollowTargetInput())
    cal = px4.params["CAL_ACC0_ID"]
    wire = px4.wire_value(cal)  # PX4 carries INT32 bytewise in the float
    assert struct.pack("<f", wire) == struct.pack("<i", 1310988) and px4.from_wire(cal, wire) == 1310988
    assert px4.wire_value(px4.params["MPC_XY_VEL_MAX"]) == 12.0
