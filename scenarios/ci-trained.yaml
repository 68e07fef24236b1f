# The CI check of the shipped trained regression model (tests/hil_trained.rs,
# issue 16 item 6): a short gravel road it was never trained on (seed 301 at
# 250 m, no side roads), both directions, the on-car protocol, the camera
# rendering only the crop at full resolution (the pixels the model sees).
#   e2e-steer hil --scenario scenarios/ci-trained.yaml --fast --params launch-configs/trained/regression.yaml
name: ci-trained
track:
  generator: {seed: 301, length_m: 250, style: gravel, lane_width_m: 4.0, side_roads: 0}
directions: [forward, reverse]
protocol: driver
node_params: ../launch-configs/hil.yaml
camera: {render: crop}
outputs: {plots: false, mcap_camera_hz: 0}
