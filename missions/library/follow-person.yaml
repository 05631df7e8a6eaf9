# A person walking along footpaths with corners.
name: follow-person
seed: 5
duration_s: 30
scenario: follow-person-v1   # filmed from 8 m behind at 15 m, 50 deg lens: a 25 x 49 px person (v0: 7 x 17 px)
# the default network; scores relative to the person's own init-frame score (it scores a person
# 0.02-0.06 where it scores a car 0.95-1.0), no long-term search (pvtpp.trackers.search)
tracker: {name: siamrpn-tiny-lt-v1, config: {relative_score: true, long_term: false, distractor_aware: false}}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 8, altitude_m: 15}
clock: lockstep
