# e2e-steer infer --params launch-configs/infer-refform-mdn.yaml tests/data/frames/*.jpg
# MDN (5 Gaussians) in the graph form of the reference export mdn-5-s1.onnx (seeded
# weights): ends in a Squeeze without axes; one scalar output named `105`.
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/refform_mdn.onnx
      formulation: steering
      output: '105'
