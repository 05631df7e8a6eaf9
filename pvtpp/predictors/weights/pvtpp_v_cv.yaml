# P_V on constant-velocity crops through the encoded cache (features: tracker-encoded): NOT shipped,
# no checkpoint beside it (docs/predictors.md has the measured figures: it learns direction for
# some velocities and gaps but not for all at once, and the direction flips from epoch to epoch).
# Run (nice -n 15, one torch thread; the 150-sequence cache takes ~12 CPU minutes to build, 1.1 GB; then
# ~40 s per epoch of 5000 samples on the shared 2-core box, about 6 ms CPU per sample):
#   nice -n 15 python -m pvtpp.cli train --config pvtpp/predictors/weights/pvtpp_v_cv.yaml \
#       --set data.feature_cache=/tmp/pvtpp-feature-cache --out pvtpp_v_cv.pt --no-progress
# Warm-started from the shipped P_V (pvtpp_v.pt), whose conv_kernel / conv_search (and the default
# tracker's neck) stay frozen: the cache holds their outputs, so a step runs only the correlation
# and the layers after it. The official P_V layout and key names throughout.
# Data: 150 smooth trajectories (pvtpp.train.trajectories, seed 3) at constant velocity (no turns,
# no acceleration noise, constant size; they still bounce off the image border), 28 frames each,
# 1280 x 720, 0.5-8 px/frame (log-uniform), boxes 30-110 px, rendered by SyntheticFrames; the
# search crops centred on the previous sampled ground truth (noise_crops: false, no input noise),
# strides 2 + 1 +- 2 = 1..5 (the acceptance's gaps 1, 2, 3, 5; official 3 + 1 +- 1), N = 12.
# Official LBv optimiser settings (AdamW lr 0.0035, weight decay 1e-4, grad clip 10, auxiliary
# loss 0.09) with batch 64, 26 epochs of 5000 samples (130 k samples; the first P_V saw 8 k, the
# official schedule 2.1 M), lr x0.1 after epoch 20.
net:
  kind: visual
  num_output: 12
  dwconv_hd: 32
sampling:
  latency_frames: 2
  jitter_frames: 2
  noise_crops: false
  samples_per_epoch: 5000
data:
  source: smooth
  seed: 3
  smooth:
    num_sequences: 150
    length_frames: 28
    width_px: 1280
    height_px: 720
    speed_min_px: 0.5
    speed_max_px: 8.0
    size_min_px: 30.0
    size_max_px: 110.0
    turn_rate: 0.0
    accel_noise: 0.0
    scale_noise: 0.0
optim:
  epochs: 26
  batch_size: 64
  lr: 0.0035
  decay_epochs: [20]
  neck_lr: 0.0
loss:
  rpn_cls: 0.0
  rpn_loc: 0.0
features: tracker-encoded
tracker: siamrpn-tiny-v1
init_checkpoint: pvtpp/predictors/weights/pvtpp_v.pt
