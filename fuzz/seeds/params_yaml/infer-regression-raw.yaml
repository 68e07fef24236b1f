# e2e-steer infer --params launch-configs/infer-regression-raw.yaml tests/data/frames/*.jpg
# Regression, raw head: output raw [1,1] rad.
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/regression_raw.onnx
      formulation: regression

