# e2e-steer infer --params launch-configs/infer-classification-logits.yaml tests/data/frames/*.jpg
# Classification, raw logits [1,512] over linspace(-4.5, 4.5, 512); argmax in the node.
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/classification_logits.onnx
      formulation: classification
      output: logits
