# e2e-steer infer --params launch-configs/infer-ebm.yaml tests/data/frames/*.jpg
# EBM (512 candidates, split first layer), argmin in the graph: steering [1,1] + energies [1,512].
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/ebm.onnx
      formulation: steering
      output: steering
