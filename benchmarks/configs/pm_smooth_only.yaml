# Cross-domain motion-factor ablation (docs/predictors.md): P_M trained on the smooth trajectories
# only (pvtpp.train.trajectories), evaluated on pvtpp.data.synthetic. Train:
#   nice -n 10 python -m pvtpp.cli train --config benchmarks/configs/pm_smooth_only.yaml --out out/pm_smooth.pt
# and the raw-motion variant with --set net.motion_factor=false --out out/pm_smooth_raw.pt
net:
  kind: motion
  num_output: 12
sampling:
  latency_frames: 3
  jitter_frames: 2
  input_noise: 0.03
  input_noise_prob: 0.5
data:
  source: smooth
  seed: 1
optim:
  epochs: 40
  decay_epochs: [20, 30, 35]
