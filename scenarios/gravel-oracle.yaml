# A 600 m gravel road with two side roads, driven both ways by the oracle
# (pure pursuit on the true geometry): the harness's reference run.
#   e2e-steer hil --scenario scenarios/gravel-oracle.yaml --fast
name: gravel-oracle
track:
  generator: {seed: 11, length_m: 600, style: gravel, lane_width_m: 4.0, side_roads: 2}
directions: [forward, reverse]
protocol: driver
node_params: ../launch-configs/hil.yaml
model:
  oracle: {gain: 1.0, noise_rad: 0.0}
