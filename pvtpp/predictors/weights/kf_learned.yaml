# The shipped learnable-KF (KF†) noise diagonals (pvtpp/predictors/weights/kf_learned.pt). Reproduce:
#   nice -n 10 python -m pvtpp.cli train --config pvtpp/predictors/weights/kf_learned.yaml \
#       --out pvtpp/predictors/weights/kf_learned.pt --no-progress
# Same data and temporal sampling as the shipped P_M (weights/pvtpp_m.yaml); the loss is L1 on the
# forecast boxes at +1..+12 frames divided by the last input box's size; starts from the official
# q = 1, r = 10, p0 = 100.
net:
  kind: kalman
  num_output: 12
sampling:
  latency_frames: 3
  jitter_frames: 2
  input_noise: 0.03
  input_noise_prob: 0.5
data:
  source: synthetic
  seed: 1
  smooth_extra: 200
optim:
  epochs: 20
  lr: 0.05
  decay_epochs: [10, 15]
