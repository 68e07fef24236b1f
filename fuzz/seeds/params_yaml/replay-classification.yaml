# Replay parameters (tests, demo, compare): classification, raw logits [1,512] over linspace(-4.5, 4.5, 512); argmax in the node.
# Node defaults otherwise (12 Hz inference, 100 ms maximum frame age).
# e2e-steer replay --params tests/data/replay/classification.yaml tests/data/demo --out /tmp/replay-classification
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../../../models/contract/classification_logits.onnx
      formulation: classification
      output: logits
