# The same road with the network of the node's parameters file (the bundled
# models are seeded random, not trained: expect the safety driver to take
# over often).
#   e2e-steer hil --scenario scenarios/gravel-model.yaml --fast
name: gravel-model
track:
  generator: {seed: 11, length_m: 600, style: gravel, lane_width_m: 4.0, side_roads: 2}
directions: [forward, reverse]
protocol: driver
node_params: ../launch-configs/hil.yaml
camera: {render: half}
