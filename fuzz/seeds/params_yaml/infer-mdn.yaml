# e2e-steer infer --params launch-configs/infer-mdn.yaml tests/data/frames/*.jpg
# MDN (5 Gaussians), best component's mean in the graph: scalar output.
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/mdn.onnx
      formulation: steering

