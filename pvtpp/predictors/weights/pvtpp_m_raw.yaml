# The motion-factor ablation of the default P_M (raw motion as the target) (pvtpp/predictors/weights/pvtpp_m_raw.pt). Reproduce with:
#   nice -n 10 python -m pvtpp.cli train --config pvtpp/predictors/weights/pvtpp_m_raw.yaml \
#       --out pvtpp/predictors/weights/pvtpp_m_raw.pt --no-progress
# Official P_M settings (LB_v5: AdamW, lr 0.01, x0.1 at 15/30/40/50/80, batch 128, 10000 samples per
# epoch, 100 epochs) except: N = 12 heads and stride 3 + 1 +- 2 frames, so that the predictor bridges
# the frame gaps of trackers up to ~166 ms per frame (the paper sets N from the largest skipped-frame
# count of the tracker it serves); data: the project's seeded synthetic trajectories (seed 1).
net:
  kind: motion
  motion_factor: false
  num_output: 12
sampling:
  latency_frames: 3
  jitter_frames: 2
data:
  source: synthetic
  seed: 1
optim:
  epochs: 100
