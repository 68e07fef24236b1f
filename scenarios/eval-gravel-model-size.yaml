# eval-gravel (the held-out gravel road 301, both ways, two side roads, the
# on-car protocol) with the cheap camera for scoring many models: 384x242,
# a fifth of the real camera's scale, so the node's crop (fitted by the
# harness from the model's own parameters) is the model's 264x68 input and
# its resize a copy; the crop rendered only, handed over raw (no JPEG).
# About 50-60x real time here, against 4.5x with eval-gravel's full-size
# crop; the trained models score the same within the figures of docs/hil.md
# ("A camera of the model's size"). --fast only.
#   e2e-steer hil --scenario scenarios/eval-gravel-model-size.yaml --fast \
#     --params launch-configs/trained/regression.yaml
name: eval-gravel-model-size
track:
  generator: {seed: 301, length_m: 700, style: gravel, lane_width_m: 4.0, side_roads: 2}
directions: [forward, reverse]
protocol: driver
node_params: ../launch-configs/hil.yaml
camera: {width_px: 384, height_px: 242, render: crop, node_crop: fit, payload: raw}
outputs: {plots: false, mcap_camera_hz: 0}
