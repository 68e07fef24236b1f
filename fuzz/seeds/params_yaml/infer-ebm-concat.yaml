# e2e-steer infer --params launch-configs/infer-ebm-concat.yaml tests/data/frames/*.jpg
# EBM in the reference export's Expand+Concat form; the node splits its head before loading it (crates/e2e-steer-core/src/model/rewrite.rs).
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/ebm_concat.onnx
      formulation: steering
      output: steering
