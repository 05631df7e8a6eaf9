# The shipped default P_M (pvtpp/predictors/weights/pvtpp_m.pt). Reproduce (about 5 minutes on the shared 2-core box):
#   nice -n 10 python -m pvtpp.cli train --config pvtpp/predictors/weights/pvtpp_m.yaml \
#       --out pvtpp/predictors/weights/pvtpp_m.pt --no-progress
# Official P_M settings (LB_v5: AdamW lr 0.01, weight decay 1e-4, grad clip 10, batch 128, 10000
# samples per epoch, k = 3) except:
# * N = 12 heads and stride 3 + 1 +- 2 frames, so that it bridges the frame gaps of trackers up to
#   ~166 ms per frame (the paper sets N from the largest skipped-frame count of its tracker);
# * lr x0.1 at epochs 50/75/90 of 100 (the official 15/30/40/50/80 has decayed to 1e-6 by epoch 50);
# * data: the project's synthetic sequences (pvtpp.data.synthetic, seed 1, 200 x 300 frames) plus
#   200 smooth trajectories (pvtpp.train.trajectories, seed 2); half of the samples get tracker-like
#   noise on their input boxes (centre 0.03 x size, log-size 0.03), as the gt-noise tracker's.
net:
  kind: motion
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
  epochs: 100
  decay_epochs: [50, 75, 90]
