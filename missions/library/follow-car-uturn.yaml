# A car drives out, makes a tight U-turn and comes back.
name: follow-car-uturn
seed: 3
duration_s: 30
scenario: follow-car-uturn-v0
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 400}   # the car drives up to 300 m in 30 s
clock: lockstep
