# The node under the real-time HIL test in the VM (tests/hil_realtime_vm.rs,
# docs/hil.md "Real-time mode"): the shipped trained regression model
# (models/trained/regression.md) with a 240x151 camera (an eighth of the
# real size in each axis) and the EBM-paper crop scaled with it (rows
# 65..108, columns 37..202, resized to 264x68), at most 1 Hz inference,
# and the timeouts widened for an emulated VM (inference 0.4-1.3 s per
# frame there; pacmod.setpoint_timeout_ms at its 2000 ms maximum). Not
# settings for a car. The harness adds the rest (speed control on the
# track's expert, the CAN interface, the engage token).
e2e_steer:
  ros__parameters:
    preprocess:
      frame_width: 240
      frame_height: 151
      crop_top: 65
      crop_bottom: 108
      crop_left: 37
      crop_right: 202
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../../../models/trained/regression.onnx
      formulation: steering
      output: steering
    node:
      inference_rate_hz: 1.0
      max_frame_age_ms: 1000.0
      camera_timeout_ms: 3000.0
      stall_timeout_ms: 4000.0
    pacmod:
      rotation_rate_rad_s: 3.0
      setpoint_timeout_ms: 2000
    speed:
      enabled: true
      trajectory_file: expert.csv
    io:
      can_interface: vcan0
      dds_discovery: localhost
