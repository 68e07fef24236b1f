# e2e-steer infer --params launch-configs/infer-refform-mae.yaml tests/data/frames/*.jpg
# Regression in the graph form of the reference export mae-s2.onnx (seeded weights,
# tools/refform_models.py): one output named `78`, [1,1]. Quoted: a name, not a position.
e2e_steer:
  ros__parameters:
    preprocess:
      jpeg_decoder: turbojpeg_crop
    model:
      path: ../models/contract/refform_mae.onnx
      formulation: steering
      output: '78'
