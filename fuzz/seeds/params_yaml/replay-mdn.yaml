# Replay parameters (tests, demo, compare): MDN raw heads (weights, means, sigmas [1,5]); heaviest component in the node.
# Node defaults otherwise (12 Hz inference, 100 ms maximum frame age).
# e2e-steer replay --params tests/data/replay/mdn.yaml tests/data/demo --out /tmp/replay-mdn
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../../../models/contract/mdn_raw.onnx
      formulation: mdn
      mdn_components: 5
