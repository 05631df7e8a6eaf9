# Manoeuvre: 30 m out, a tight U-turn (8 m radius) at 8 m/s ~5 s into the flight, straight back
# past the drone; gusty crosswind, shaky gimbal.
name: manoeuvre-uturn
seed: 14
duration_s: 20
scenario: follow-car-v1
target: {path: {type: uturn, length_m: 30, turn_radius_m: 8, speed_m_s: 8}}
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 400}
clock: lockstep
