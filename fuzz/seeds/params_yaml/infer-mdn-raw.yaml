# e2e-steer infer --params launch-configs/infer-mdn-raw.yaml tests/data/frames/*.jpg
# MDN raw heads: weights (softmax), means, sigmas [1,5]; best component in the node.
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/mdn_raw.onnx
      formulation: mdn
      mdn_components: 5
