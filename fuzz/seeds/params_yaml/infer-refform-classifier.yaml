# e2e-steer infer --params launch-configs/infer-refform-classifier.yaml tests/data/frames/*.jpg
# Classification (512 bins) in the graph form of the reference export classifier-512.onnx
# (seeded weights): ArgMax and Gather in the graph, one output named `81`, [1].
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/refform_classifier.onnx
      formulation: steering
      output: '81'
