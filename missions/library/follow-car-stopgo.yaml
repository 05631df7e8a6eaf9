# Stop-and-go traffic: stops and sudden accelerations.
name: follow-car-stopgo
seed: 4
duration_s: 30
scenario: follow-car-stopgo-v0
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 400}   # the car drives up to 300 m in 30 s
clock: lockstep
