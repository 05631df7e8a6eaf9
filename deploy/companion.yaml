# The companion on a Jetson with the autopilot on TELEM2 (docs/field.md). Copy to /etc/pvtpp/companion.yaml.
vehicle:
  url: serial:/dev/ttyTHS1:921600   # the 40-pin header's UART (pins 8 TX, 10 RX); `companion doctor` checks it
  autopilot: auto                   # PX4 or ArduPilot, from the HEARTBEAT
camera:
  url: device:0                     # /dev/video0 (V4L2); rtsp://... or gst:... (a pipeline ending in appsink)
  hfov_deg: 90.0                    # the lens's horizontal field of view (live frames carry no intrinsics)
gcs:
  url: vehicle                      # the ground station's TRACK commands arrive through the autopilot's routing
tracking:
  tracker: siamrpn-tiny-onnx        # the default tracker's ONNX export on ONNX Runtime (no torch)
  tracker_config:
    providers: [CPUExecutionProvider]   # first available wins; CUDAExecutionProvider with onnxruntime-gpu
    threads: 1
  predictor: pvtpp-m                # runs on its NumPy weights (pvtpp_m.npz) where torch is absent
  latency: measured
log:
  path: /var/log/pvtpp/flight_log.jsonl
  ground_truth: false               # no simulator here
