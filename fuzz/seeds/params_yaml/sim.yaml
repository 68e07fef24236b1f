# e2e-steer against the simulated PACMod (tests, HIL bench, demos):
#   e2e-steer run --params launch-configs/sim.yaml --sim-pacmod
# or on a vcan / bench CAN interface with `e2e-steer pacmod-sim --can vcan0`:
#   e2e-steer run --params launch-configs/sim.yaml --can vcan0
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_threads: 2  # as on the car (lexus.yaml)
    model:
      path: ../models/contract/ebm.onnx
      formulation: steering
      output: steering
    node:
      inference_rate_hz: 12.0
      max_frame_age_ms: 100.0
      camera_timeout_ms: 250.0
    speed:
      enabled: false
    io:
      # simulation only: any std_msgs/Bool true on /e2e_steer/engage engages
      # (the car's lexus.yaml keeps the default, token)
      engage_auth: open
      can_interface: vcan0
      intervention_log: /tmp/e2e-steer-sim-interventions.jsonl
      publish_can_frames: true
