# Replay parameters (tests, demo, compare): EBM raw energies [1,512] over linspace(-4.5, 4.5, 512); argmin in the node.
# Node defaults otherwise (12 Hz inference, 100 ms maximum frame age).
# e2e-steer replay --params tests/data/replay/ebm.yaml tests/data/demo --out /tmp/replay-ebm
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../../../models/contract/ebm_energies.onnx
      formulation: ebm
      output: energies
