# The closed-loop test of the trained models (docs/evaluation.md): the
# held-out asphalt road 401 of tools/train/make_sim_recordings.sh (asphalt was
# never trained on), both ways, two side roads, the on-car protocol; the camera's
# look is the harness default (not one of the training roads' looks).
#   e2e-steer hil compare --scenario scenarios/eval-asphalt.yaml \
#     --params launch-configs/trained/ebm.yaml --params launch-configs/trained/regression.yaml --vista
name: eval-asphalt
track:
  generator: {seed: 401, length_m: 700, style: asphalt, lane_width_m: 4.0, side_roads: 2}
directions: [forward, reverse]
protocol: driver
node_params: ../launch-configs/hil.yaml
camera: {render: crop}
