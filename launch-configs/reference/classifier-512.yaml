# e2e-steer infer --params launch-configs/reference/classifier-512.yaml tests/data/frames/*.jpg
# The paper authors' export classifier-512.onnx: classification, 512 bins (ArgMax and Gather in the graph).
# Not in the repository (no licence): put it in models/reference/ first
# (scripts/fetch-reference-models.sh, models/README.md).
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../../models/reference/classifier-512.onnx
      formulation: steering
      output: '81'
