# pvtpp-m-v2 (pvtpp/predictors/weights/pvtpp_m_v2.pt): the shipped P_M (weights/pvtpp_m.pt) fine-tuned
# on closed-loop flights as well. Reproduce (nice -n 15; the 24 flights ~15 min, the training a few):
#   python benchmarks/flight_training_set.py --out out/pm-flights
#   nice -n 15 python -m pvtpp.cli train --config pvtpp/predictors/weights/pvtpp_m_v2.yaml \
#       --out pvtpp/predictors/weights/pvtpp_m_v2.pt --no-progress
#   python -c "from pvtpp.predictors.loading import write_numpy_weights; write_numpy_weights('pvtpp/predictors/weights/pvtpp_m_v2.pt')"
# Half of the samples are pvtpp_m.yaml's (synthetic + smooth, Gaussian input noise on half of them),
# half come from the training flights (data.source flight-logs: 24 seeded random-route flights of
# follow-car-v1's road, gt-noise / siamrpn-tiny-v1 / siamrpn-tiny-v2 at 45 / 71 / 166 ms, none of them
# an evaluation mission): the target in the companion's stabilised view, the strides of the
# flights' own results, half of those samples with the logged trackers' errors on their inputs.
net:
  kind: motion
  num_output: 12
  motion_convention: project   # as pvtpp_m.pt, its starting point, takes its motions in flight
sampling:
  latency_frames: 3
  jitter_frames: 2
  input_noise: 0.03
  input_noise_prob: 0.5
data:
  source: synthetic
  seed: 1
  smooth_extra: 200
  mix:
    - source: flight-logs
      path: out/pm-flights
      weight: 0.5
optim:
  epochs: 20
  lr: 0.002
  decay_epochs: [14, 18]
init_checkpoint: pvtpp/predictors/weights/pvtpp_m.pt
