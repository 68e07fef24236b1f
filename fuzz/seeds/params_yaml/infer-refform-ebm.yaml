# e2e-steer infer --params launch-configs/infer-refform-ebm.yaml tests/data/frames/*.jpg
# EBM (512 candidates) in the graph form of the reference exports ebm-*.onnx (seeded
# weights): the candidate-fusion head (Tile / Expand / Where / Concat before the Gemm
# stack), which the node splits; outputs `156` [1,1] (the angle) and `onnx::ArgMin_132`
# [1,512] (the energies), chosen here by position.
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/refform_ebm.onnx
      formulation: steering
      output: 0
      energies_output: 1
