# Manoeuvre: a 90-degree right turn at an intersection at 10 m/s (12 m corner radius, ~8 m/s^2),
# from ~3.5 s to ~5.5 s into the flight; gusty crosswind and the shaky gimbal of follow-car-v1.
name: manoeuvre-turn90
seed: 11
duration_s: 20
scenario: follow-car-v1
target: {path: {type: waypoints, points_ne_m: [[0, 0], [30, 0], [30, 250]], speed_m_s: 10, accel_m_s2: 3, corner_radius_m: 12}}
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 400}
clock: lockstep
