# The shipped default P_V (pvtpp/predictors/weights/pvtpp_v.pt). Reproduce (about 25 minutes on the
# shared 2-core box, one torch thread):
#   nice -n 10 python -m pvtpp.cli train --config pvtpp/predictors/weights/pvtpp_v.yaml \
#       --out pvtpp/predictors/weights/pvtpp_v.pt --no-progress
# Features: the default tracker's (siamrpn-tiny-v1, shipped weights) template and search features of
# the project's synthetic sequences (pvtpp.data.synthetic, seed 1, 200 x 300 frames), crops centred on
# the previous sampled ground truth as the official sampler does. Official LBv settings (AdamW lr
# 0.0035, weight decay 1e-4, grad clip 10, k = 3, auxiliary loss 0.09) except:
# * dwconv_hd = 32 (the paper's default 64; a "Dimension analysis" option) to halve the compute and
#   keep the file small;
# * N = 12 heads and stride 3 + 1 +- 2, as the shipped P_M;
# * a CPU budget: 8 epochs of 1024 samples, batch 32, lr x0.1 after epoch 6 (official: 210 x 10000,
#   batch 128);
# * the tracker stays frozen (neck_lr 0, no RPN losses), so the features at run time are exactly the
#   stock default tracker's (joint training would need the trained neck shipped with the tracker);
# * half of the samples get tracker-like noise on their input boxes, as for P_M.
net:
  kind: visual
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
optim:
  epochs: 8
  batch_size: 32
  lr: 0.0035
  decay_epochs: [6]
  neck_lr: 0.0
loss:
  rpn_cls: 0.0
  rpn_loc: 0.0
features: tracker
tracker: siamrpn-tiny-v1
