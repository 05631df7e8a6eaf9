# Manoeuvre: a person stands 1.5 s, turns left and runs off at 4 m/s (2.5 m/s^2), then turns right
# (follow-person-v1: the park of v0, filmed from 8 m behind at 15 m; 1 m corners).
name: manoeuvre-person-run
seed: 19
duration_s: 20
scenario: follow-person-v1   # filmed from 8 m behind at 15 m, 50 deg lens: a 25 x 49 px person (v0: 7 x 17 px)
target: {path: {type: waypoints, points_ne_m: [[0, 0], [3, 0], [3, -30], [60, -30]], speed_m_s: 4, accel_m_s2: 2.5, decel_m_s2: 3, corner_radius_m: 1, start_delay_s: 1.5}}
# the default tracker (v1's weights) scores a person 0.02-0.06 at any size (a car: 0.95-1.0), below the
# companion's min_score 0.15, and fails with tracking-never-started; v2's weights were trained on
# persons too (docs/missions.md, "Small targets")
tracker: {name: siamrpn-tiny-adaptive-v2}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 8, altitude_m: 15, geofence_radius_m: 300}
clock: lockstep
