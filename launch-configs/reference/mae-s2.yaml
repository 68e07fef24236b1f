# e2e-steer infer --params launch-configs/reference/mae-s2.yaml tests/data/frames/*.jpg
# The paper authors' export mae-s2.onnx: regression (MAE loss).
# Not in the repository (no licence): put it in models/reference/ first
# (scripts/fetch-reference-models.sh, models/README.md).
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../../models/reference/mae-s2.onnx
      formulation: steering
      output: '78'
