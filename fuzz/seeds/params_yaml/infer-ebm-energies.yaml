# e2e-steer infer --params launch-configs/infer-ebm-energies.yaml tests/data/frames/*.jpg
# EBM raw energies [1,512] over linspace(-4.5, 4.5, 512); argmin in the node.
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/ebm_energies.onnx
      formulation: ebm
      output: energies
