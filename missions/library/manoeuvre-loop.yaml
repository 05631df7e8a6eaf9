# Manoeuvre: a full loop (a roundabout taken all the way round): four right turns of 8 m radius
# at 7 m/s, back onto the road it came in on; gusty crosswind, shaky gimbal.
name: manoeuvre-loop
seed: 13
duration_s: 20
scenario: follow-car-v1
target: {path: {type: waypoints, points_ne_m: [[0, 0], [25, 0], [25, 20], [5, 20], [5, 0], [200, 0]], speed_m_s: 7, accel_m_s2: 3, corner_radius_m: 8}}
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 400}
clock: lockstep
