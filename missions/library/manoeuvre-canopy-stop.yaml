# Manoeuvre: the car stops for 5 s under a wide tree ~6 s in and drives on (follow-car-canopy-v0):
# hidden longer than the coast limit, the track is lost and the target comes back where it went
# under; the companion re-acquires it (tracking.reacquire) or holds to the end. Gusty, shaky gimbal.
name: manoeuvre-canopy-stop
seed: 19
duration_s: 20
scenario: follow-car-canopy-v0
tracker: {name: siamrpn-tiny-adaptive-v1}
latency: {profile: xavier-siamrpn-mobile-v1}   # Jetson AGX Xavier, SiamRPN++ Mobile (~45 ms), emulated
predictor: {name: pvtpp-m}
control: {standoff_m: 20, altitude_m: 25, geofence_radius_m: 400}
clock: lockstep
