# Manoeuvre: a person stands 1.5 s, turns left and runs off at 4 m/s (2.5 m/s^2), then turns right
# (follow-person-v1: the park of v0, filmed from 10 m behind at 10 m; 1 m corners).
name: manoeuvre-person-run
seed: 19
duration_s: 20
scenario: follow-person-v1   # filmed from 10 m behind at 10 m, 60 deg lens: a 24 x 63 px person (v0: 7 x 17 px, untrackable)
target: {path: {type: waypoints, points_ne_m: [[0, 0], [3, 0], [3, -30], [60, -30]], speed_m_s: 4, accel_m_s2: 2.5, decel_m_s2: 3, corner_radius_m: 1, start_delay_s: 1.5}}
tracker: {name: siamrpn-tiny-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 10, altitude_m: 10, geofence_radius_m: 300}
clock: lockstep
