# Manoeuvre: under an avenue of trees 4-9 s in, past a parked green look-alike between them, an
# oncoming one meeting it under the trees (follow-car-trees-v0); gusty, shaky gimbal.
name: manoeuvre-trees
seed: 18
duration_s: 20
scenario: follow-car-trees-v0
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 400}
clock: lockstep
