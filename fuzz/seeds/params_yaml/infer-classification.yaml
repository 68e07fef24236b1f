# e2e-steer infer --params launch-configs/infer-classification.yaml tests/data/frames/*.jpg
# Classification (512 bins), argmax + gather in the graph: output steering [1].
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/classification.onnx
      formulation: steering

