# P_V on the feature cache (data.feature_cache): NOT shipped, no checkpoint beside it (the run did
# not finish an epoch on the shared box; docs/predictors.md has the measured figures). The default
# tracker's (siamrpn-tiny-v1) frozen backbone features of 4 synthetic sequences of 100 frames
# (seed 1), cached once for every frame at every stride 2..6 (6 min wall, 185 MB), then 3 epochs of
# 10000 samples drawn from them (30 k samples, against the shipped P_V's 8 k; ~12 CPU minutes per
# epoch at 74 ms per sample). Run (nice -n 15):
#   nice -n 15 python -m pvtpp.cli train --config pvtpp/predictors/weights/pvtpp_v_cached.yaml \
#       --set data.feature_cache=/tmp/pvtpp-feature-cache --out pvtpp_v_cached.pt --no-progress
# Warm-started from the shipped P_V; the search crops are centred on the ground truth
# (sampling.noise_crops: false) so that they are cached; the input noise stays on the motions.
net:
  kind: visual
  num_output: 12
  dwconv_hd: 32
sampling:
  latency_frames: 3
  jitter_frames: 2
  input_noise: 0.03
  input_noise_prob: 0.5
  noise_crops: false
  samples_per_epoch: 10000
data:
  source: synthetic
  seed: 1
  synthetic:
    n_sequences: 4
    n_frames: 100
optim:
  epochs: 3
  batch_size: 64
  lr: 0.0035
  decay_epochs: [2]
  neck_lr: 0.0
loss:
  rpn_cls: 0.0
  rpn_loc: 0.0
features: tracker
tracker: siamrpn-tiny-v1
init_checkpoint: pvtpp/predictors/weights/pvtpp_v.pt
