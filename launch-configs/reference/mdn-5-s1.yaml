# e2e-steer infer --params launch-configs/reference/mdn-5-s1.yaml tests/data/frames/*.jpg
# The paper authors' export mdn-5-s1.onnx: MDN, 5 Gaussians (the mean of the heaviest component in the graph, a scalar).
# Not in the repository (no licence): put it in models/reference/ first
# (scripts/fetch-reference-models.sh, models/README.md).
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../../models/reference/mdn-5-s1.onnx
      formulation: steering
      output: '105'
