# Replay parameters (tests, demo, compare): regression, the angle decoded in the graph ([1,1] rad).
# Node defaults otherwise (12 Hz inference, 100 ms maximum frame age).
# e2e-steer replay --params tests/data/replay/regression.yaml tests/data/demo --out /tmp/replay-regression
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../../../models/contract/regression.onnx
      formulation: steering
