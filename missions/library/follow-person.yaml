# A person walking along footpaths with corners.
name: follow-person
seed: 5
duration_s: 30
scenario: follow-person-v1   # filmed from 10 m behind at 10 m, 60 deg lens: a 24 x 63 px person (v0: 7 x 17 px, untrackable)
tracker: {name: siamrpn-tiny-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 10, altitude_m: 10}
clock: lockstep
