# Manoeuvre: an S-bend road at 14 m/s (8 m amplitude, 100 m wavelength: ~6 m/s^2 at the apexes);
# gusty crosswind, shaky gimbal.
name: manoeuvre-sbend
seed: 16
duration_s: 20
scenario: follow-car-v1
target: {path: {type: scurve, length_m: 600, amplitude_m: 8, wavelength_m: 100, speed_m_s: 14, accel_m_s2: 4}}
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 600}   # up to 280 m in 20 s
clock: lockstep
