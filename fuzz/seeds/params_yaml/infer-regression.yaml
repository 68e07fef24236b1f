# e2e-steer infer --params launch-configs/infer-regression.yaml tests/data/frames/*.jpg
# Regression, decoding in the graph: output steering [1,1] rad.
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/regression.onnx
      formulation: steering

