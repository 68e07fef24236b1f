# e2e-steer under the HIL harness (docs/hil.md): 1920x1208 JPEG camera at
# 30 Hz, 12 Hz inference, the EBM-paper crop, speed control on (the
# harness points speed.trajectory_file at the track's expert and sets
# speed.target.scale to the scenario's speed_fraction).
#   e2e-steer hil --scenario scenarios/gravel-oracle.yaml --fast
e2e_steer:
  ros__parameters:
    preprocess:
      crop_top: 520
      crop_bottom: 864
      crop_left: 300
      crop_right: 1620
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/regression.onnx
      formulation: steering
      output: steering
    node:
      inference_rate_hz: 12.0
      max_frame_age_ms: 100.0
      camera_timeout_ms: 250.0
      stall_timeout_ms: 300.0
    pacmod:
      rotation_rate_rad_s: 3.0
    speed:
      enabled: true
      trajectory_file: expert.csv
    io:
      can_interface: vcan0
