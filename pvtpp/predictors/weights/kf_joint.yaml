# The shipped KF‡ noise diagonals (pvtpp/predictors/weights/kf_joint.pt): the learnable KF trained
# jointly with the tracker (pvtpp.train.kalman_joint). Reproduce (needs the feature cache; nice -n 15):
#   nice -n 15 python -m pvtpp.cli train --config pvtpp/predictors/weights/kf_joint.yaml \
#       --set data.feature_cache=/tmp/pvtpp-feature-cache --out pvtpp/predictors/weights/kf_joint.pt --no-progress
# The measurements are the default tracker's (siamrpn-tiny-v1) own boxes on its search crops of the
# P_V cache's data (4 synthetic sequences of 100 frames, strides 2..6); the filter starts from
# the official q = 1, r = 10, p0 = 100 and the loss is KF†'s (L1 on the forecasts at +1..+12 divided
# by the last input box's size). The tracker stays frozen (neck_lr 0, no RPN losses), so the run-time
# tracker is the stock default one (the joint path with neck and head training is tested).
net:
  kind: kalman-joint
  num_output: 12
sampling:
  latency_frames: 3
  jitter_frames: 2
  input_noise: 0.03
  input_noise_prob: 0.5
  noise_crops: false
  samples_per_epoch: 1024
data:
  source: synthetic
  seed: 1
  synthetic:
    n_sequences: 4
    n_frames: 100
optim:
  epochs: 4
  batch_size: 64
  lr: 0.05
  decay_epochs: [3]
  neck_lr: 0.0
loss:
  rpn_cls: 0.0
  rpn_loc: 0.0
features: tracker
tracker: siamrpn-tiny-v1
