# The closed-loop test of the trained models (docs/evaluation.md): the
# held-out gravel road 301 of tools/train/make_sim_recordings.sh (never
# trained on), both ways, two side roads, the on-car protocol; the camera's
# look is another seed of the renderer's texture, light, shadows and sensor noise
# (look 2; eval-gravel.yaml is look 1): the spread over looks is the
# evaluation's spread (docs/evaluation.md).
#   e2e-steer hil compare --scenario scenarios/eval-gravel.yaml \
#     --params launch-configs/trained/ebm.yaml --params launch-configs/trained/regression.yaml --vista
name: eval-gravel-look2
track:
  generator: {seed: 301, length_m: 700, style: gravel, lane_width_m: 4.0, side_roads: 2}
directions: [forward, reverse]
protocol: driver
node_params: ../launch-configs/hil.yaml
camera: {render: crop, texture_seed: 8, time_of_day_h: 10.0, shadows: 0.3, sensor_noise: 1.0}
