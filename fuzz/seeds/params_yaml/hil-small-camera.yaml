# The node under the HIL harness's tests (tests/hil_fast.rs): launch-configs/
# hil.yaml with a 960x604 camera (half the real size, so the tests render
# a quarter of the pixels) and the EBM-paper crop scaled with it (rows
# 260..432, columns 150..810 -> 264x68). The model is the bundled
# seeded-random regression network: not trained, so it steers badly.
e2e_steer:
  ros__parameters:
    preprocess:
      frame_width: 960
      frame_height: 604
      crop_top: 260
      crop_bottom: 432
      crop_left: 150
      crop_right: 810
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../../../models/contract/regression.onnx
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
