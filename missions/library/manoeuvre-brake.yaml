# Manoeuvre: up to 12 m/s, then hard braking (7 m/s^2) to a stop 4 s into the drive, 3 s
# standing, pulling away hard (3.5 m/s^2), and again; gusty crosswind, shaky gimbal.
name: manoeuvre-brake
seed: 15
duration_s: 20
scenario: follow-car-v1
target: {path: {type: straight, length_m: 600, speed_m_s: 12, accel_m_s2: 3.5, decel_m_s2: 7, stop_every_s: 4, stop_duration_s: 3}}
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 400}
clock: lockstep
