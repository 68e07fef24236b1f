# e2e-steer infer --params launch-configs/reference/ebm-512-s1.yaml tests/data/frames/*.jpg
# The paper authors' export ebm-512-s1.onnx: EBM, 512 candidates; the argmin in the graph.
# Outputs: `156` [1,1] (the angle) and `onnx::ArgMin_132` [1,512] (the energies).
# The node splits its candidate-fusion head at load (crates/e2e-steer-core/src/model/rewrite.rs).
# Not in the repository (no licence): put it in models/reference/ first
# (scripts/fetch-reference-models.sh, models/README.md).
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../../models/reference/ebm-512-s1.onnx
      formulation: steering
      output: '156'
      energies_output: onnx::ArgMin_132
