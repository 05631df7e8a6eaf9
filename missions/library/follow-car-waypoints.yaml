# The straight-road world with the target's path replaced by a mission-defined route (issue 8's example).
name: follow-car-waypoints
seed: 7
duration_s: 30
scenario: follow-car-v0
target: {path: {type: waypoints, points_ne_m: [[0, 0], [80, 0], [120, 40]], speed_m_s: 8}}
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 400}   # the car drives up to 300 m in 30 s
clock: lockstep
