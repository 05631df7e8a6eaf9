# A person walking along footpaths with corners.
name: follow-person
seed: 5
duration_s: 30
scenario: follow-person-v0
tracker: {name: siamrpn-tiny-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25}
clock: lockstep
