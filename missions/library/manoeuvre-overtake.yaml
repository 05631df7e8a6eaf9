# Manoeuvre: a red look-alike overtakes at 13 m/s ~4.5 s in and cuts into the target's lane ahead
# of it, while a second one crosses the road ahead (follow-car-overtake-v0); gusty, shaky gimbal.
name: manoeuvre-overtake
seed: 17
duration_s: 20
scenario: follow-car-overtake-v0
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 400}
clock: lockstep
