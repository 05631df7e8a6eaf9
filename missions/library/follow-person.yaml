# A person walking along footpaths with corners.
name: follow-person
seed: 5
duration_s: 30
scenario: follow-person-v1   # filmed from 8 m behind at 15 m, 50 deg lens: a 25 x 49 px person (v0: 7 x 17 px)
# the default tracker (v1's weights) scores a person 0.02-0.06 at any size (a car: 0.95-1.0), below the
# companion's min_score 0.15, and fails with tracking-never-started; v2's weights were trained on
# persons too (docs/missions.md, "Small targets")
tracker: {name: siamrpn-tiny-adaptive-v2}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 8, altitude_m: 15}
clock: lockstep
