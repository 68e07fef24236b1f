# The node under the real-time HIL test in the VM (tests/hil_realtime_vm.rs,
# docs/hil.md "Real-time mode"): the shipped trained regression model
# (models/trained/regression.md) with a 480x302 camera (a quarter of the
# real size in each axis, so the emulated VM can render and decode it in
# time) and the EBM-paper crop scaled with it (rows 130..216, columns
# 75..405 -> 264x68), 10 Hz inference. The harness adds the rest (speed
# control on the track's expert, the CAN interface, the engage token).
e2e_steer:
  ros__parameters:
    preprocess:
      frame_width: 480
      frame_height: 302
      crop_top: 130
      crop_bottom: 216
      crop_left: 75
      crop_right: 405
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../../../models/trained/regression.onnx
      formulation: steering
      output: steering
    node:
      inference_rate_hz: 10.0
      max_frame_age_ms: 250.0
      camera_timeout_ms: 500.0
      stall_timeout_ms: 600.0
    pacmod:
      rotation_rate_rad_s: 3.0
    speed:
      enabled: true
      trajectory_file: expert.csv
    io:
      can_interface: vcan0
