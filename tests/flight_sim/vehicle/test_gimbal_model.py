import dataclasses
import math

import numpy as np
import pytest

from flight_sim.gimbal import Gimbal, GimbalLimits, GimbalShake, euler_to_quaternion, quaternion_to_euler

NAN = math.nan


def _run(g, seconds, vehicle_yaw=0.0, dt=1 / 300):
    for _ in range(round(seconds / dt)):
        g.step(dt, vehicle_yaw)


def test_first_order_response_and_rate_limit():
    g = Gimbal(GimbalLimits(tau_s=0.1, max_rate_deg_s=200.0), pitch_deg=0.0)
    g.set_pitchyaw(-10.0, NAN, NAN, NAN)
    _run(g, 0.1)  # one time constant: 1 - 1/e of the way
    assert -6.6 < g.pitch_deg < -6.1
    g = Gimbal(GimbalLimits(tau_s=0.1, max_rate_deg_s=60.0), pitch_deg=0.0)
    g.set_pitchyaw(-10.0, NAN, NAN, NAN)
    _run(g, 1.0)
    assert abs(g.pitch_deg - -10.0) < 0.01
    g.set_pitchyaw(-90.0, NAN, NAN, NAN)
    _run(g, 0.5)
    assert abs(g.pitch_deg - (-10.0 - 30.0)) < 1.0  # saturated at 60 deg/s
    assert abs(g.pitch_rate_deg_s - -60.0) < 0.5


def test_nan_semantics_and_limits():
    g = Gimbal(pitch_deg=-20.0)
    g.set_pitchyaw(NAN, 45.0, -10.0, NAN)  # pitch by rate, yaw by angle
    _run(g, 1.0)
    assert abs(g.yaw_deg - 45.0) < 0.01 and -31.0 < g.pitch_deg < -29.0
    g.set_pitchyaw(NAN, NAN, NAN, NAN)  # nothing set: axes keep doing what they did
    _run(g, 1.0)
    assert -41.0 < g.pitch_deg < -39.0
    g.set_pitchyaw(-200.0, 500.0, NAN, NAN)
    _run(g, 3.0)
    assert g.pitch_deg == pytest.approx(-90.0) and g.yaw_deg == pytest.approx(
        140.0
    )  # 500 wraps to 140, inside the yaw limits
    with pytest.raises(ValueError, match="infinite"):
        g.set_pitchyaw(math.inf, NAN, NAN, NAN)


def test_earth_frame_yaw_lock_counters_vehicle_turns():
    g = Gimbal()
    g.set_pitchyaw(NAN, 30.0, NAN, NAN, flags=16)  # YAW_LOCK: 30 deg in the earth frame
    _run(g, 1.0, vehicle_yaw=0.0)
    assert abs(g.yaw_deg - 30.0) < 0.01
    _run(g, 1.0, vehicle_yaw=50.0)
    assert abs(g.yaw_deg - -20.0) < 0.01 and abs(g.attitude.yaw_earth_deg - 30.0) < 0.01
    assert g.yaw_locked_to_earth


def test_quaternion_round_trip():
    q = euler_to_quaternion(0.0, math.radians(-40), math.radians(25))
    r, p, y = quaternion_to_euler(q)
    assert abs(r) < 1e-12 and abs(math.degrees(p) + 40) < 1e-9 and abs(math.degrees(y) - 25) < 1e-9


def _shake_series(shake, seconds, dt=1 / 240):
    xs = []
    for _ in range(round(seconds / dt)):
        shake.step(dt)
        xs.append(tuple(shake.x))
    return np.array(xs)


def test_shake_has_the_asked_rms_and_frequency():
    dt = 1 / 240
    x = _shake_series(GimbalShake(0.5, freq_hz=4.0, damping=0.3, seed=3), 200.0, dt)
    std = x.std(axis=0)
    assert std == pytest.approx([0.5, 0.5], rel=0.12)  # ~1500 correlation times: a few % of noise
    assert abs(x.mean(axis=0)).max() < 0.05
    # the spectrum peaks near the resonance (damping 0.3: at f sqrt(1 - 2 zeta^2) = 0.9 f)
    spec = np.abs(np.fft.rfft(x[:, 0] - x[:, 0].mean())) ** 2
    freqs = np.fft.rfftfreq(len(x), dt)
    smooth = np.convolve(spec, np.ones(200) / 200, mode="same")
    assert 3.0 < freqs[int(np.argmax(smooth))] < 4.6
    # the two axes are independent
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 0.1


def test_shake_is_seeded_and_zero_rms_is_a_perfect_gimbal():
    a = _shake_series(GimbalShake(0.4, seed=7), 2.0)
    b = _shake_series(GimbalShake(0.4, seed=7), 2.0)
    c = _shake_series(GimbalShake(0.4, seed=8), 2.0)
    assert np.array_equal(a, b) and not np.allclose(a, c)
    assert not _shake_series(GimbalShake(0.0, seed=7), 1.0).any()
    with pytest.raises(ValueError, match="rms_deg"):
        GimbalShake(-0.1)
    with pytest.raises(ValueError, match="freq_hz"):
        GimbalShake(0.1, freq_hz=0.0)


def test_shake_moves_the_camera_not_the_setpoint_dynamics():
    plain = Gimbal(pitch_deg=-40.0)
    shaky = Gimbal(pitch_deg=-40.0, shake=GimbalShake(0.6, seed=1))
    for g in (plain, shaky):
        g.set_pitchyaw(-50.0, 10.0, NAN, NAN)
        _run(g, 0.7)
    # the stabilised angles (what setpoints drive) are the same; the actual attitude carries the shake
    assert shaky.pitch_deg == plain.pitch_deg and shaky.yaw_deg == plain.yaw_deg
    assert shaky.actual_pitch_deg == shaky.pitch_deg + shaky.shake.x[0] != shaky.pitch_deg
    assert shaky.attitude.pitch_deg == shaky.actual_pitch_deg
    assert shaky.attitude.yaw_deg == shaky.actual_yaw_deg == shaky.yaw_deg + shaky.shake.x[1]
    _, p, y = quaternion_to_euler(shaky.quaternion())
    assert math.degrees(p) == pytest.approx(shaky.actual_pitch_deg, abs=1e-9)
    assert math.degrees(y) == pytest.approx(shaky.actual_yaw_deg, abs=1e-9)
    assert plain.actual_pitch_deg == plain.pitch_deg and plain.attitude.pitch_deg == plain.pitch_deg


def test_the_camera_mount_is_the_actual_attitude():
    from flight_sim.scene.scenarios import GimbalShakeSpec
    from flight_sim.timebase import choose_rates
    from flight_sim.vehicle import SimVehicle, VehicleConfig

    tb = choose_rates(30, 50)
    cfg = VehicleConfig(start_ned_m=(0.0, 0.0, -20.0), gimbal_start_pitch_deg=-45.0, seed=2)
    plain = SimVehicle(tb, cfg)
    shaky = SimVehicle(tb, dataclasses.replace(cfg, gimbal_shake=GimbalShakeSpec(rms_deg=0.5)))
    for _ in range(48):
        plain.step()
        shaky.step()
    m, g = shaky.camera_mount(), shaky.gimbal
    assert m.pitch_deg == g.actual_pitch_deg != g.pitch_deg
    assert plain.camera_mount().pitch_deg == plain.gimbal.pitch_deg
    assert abs(m.pitch_deg - plain.camera_mount().pitch_deg) > 1e-3  # the shake shows
