# Manoeuvre: a zig-zag at 9 m/s: a 90-degree right, a 90-degree left, then a sharp 125-degree
# turn (6 m corners); gusty crosswind, shaky gimbal.
name: manoeuvre-zigzag
seed: 12
duration_s: 20
scenario: follow-car-v1
target: {path: {type: waypoints, points_ne_m: [[0, 0], [35, 0], [35, 35], [70, 35], [45, 70], [-40, 190]], speed_m_s: 9, accel_m_s2: 3, corner_radius_m: 6}}
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 400}
clock: lockstep
