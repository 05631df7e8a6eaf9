# The shipped default P_MV (pvtpp/predictors/weights/pvtpp_mv.pt). Reproduce (about 20 minutes on the
# shared 2-core box, one torch thread; needs the shipped pvtpp_m.pt):
#   nice -n 10 python -m pvtpp.cli train --config pvtpp/predictors/weights/pvtpp_mv.yaml \
#       --out pvtpp/predictors/weights/pvtpp_mv.pt --no-progress
# Warm-started from the shipped P_M (init_checkpoint; joint_from_motion: the motion encoder and
# decoders are P_M's, the visual half of the fusion layer starts at zero), then trained jointly on
# the default tracker's (siamrpn-tiny-v1) features of P_M's data: the project's synthetic
# sequences (seed 1, 200 x 300 frames) and 200 smooth trajectories (seed 2) rendered the same way
# (SyntheticFrames). Official MV loss weights (motion 0.1, visual 0.1, joint 1.0, auxiliary 0.09),
# AdamW, weight decay 1e-4, grad clip 10, k = 3, except:
# * dwconv_hd = 32 (paper default 64), N = 12 heads and stride 3 + 1 +- 2, as the shipped P_M;
# * lr 0.001 (official 0.01 from scratch; the warm start needs less), 8 epochs of 1024 samples,
#   batch 32, lr x0.1 after epoch 6 (official: 280 x 10000, batch 128);
# * the tracker stays frozen (neck_lr 0, no RPN losses), so the run-time features are exactly the
#   stock default tracker's;
# * half of the samples get tracker-like noise on their input boxes, as for P_M.
net:
  kind: joint
  num_output: 12
  dwconv_hd: 32
sampling:
  latency_frames: 3
  jitter_frames: 2
  input_noise: 0.03
  input_noise_prob: 0.5
  samples_per_epoch: 1024
data:
  source: synthetic
  seed: 1
  smooth_extra: 200
optim:
  epochs: 8
  batch_size: 32
  lr: 0.001
  decay_epochs: [6]
  neck_lr: 0.0
loss:
  rpn_cls: 0.0
  rpn_loc: 0.0
features: tracker
tracker: siamrpn-tiny-v1
init_checkpoint: pvtpp/predictors/weights/pvtpp_m.pt
