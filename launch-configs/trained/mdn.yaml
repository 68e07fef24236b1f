# The car's parameters (lexus.yaml) with the trained `mdn` model
# (models/trained/mdn.md). Only the model differs from lexus.yaml.
#   e2e-steer infer --params launch-configs/trained/mdn.yaml tests/data/frames/*.jpg
e2e_steer:
  ros__parameters:
    preprocess:
      # the EBM-paper crop of the 1920x1208 Sekonix frame (rows 520..864, cols 300..1620)
      crop_top: 520
      crop_bottom: 864
      crop_left: 300
      crop_right: 1620
      jpeg_decoder: turbojpeg_crop
      # with restart markers in the camera's JPEGs, decode the crop's band on
      # two threads (no effect without them; docs/performance.md)
      jpeg_threads: 2
    model:
      # the trained regression model (models/trained/regression.md): the best
      # of the six in the HIL evaluation (docs/evaluation.md), but trained on
      # synthetic roads only; for the car, train on the car's own recordings
      # (tools/train/README.md) or use the paper's export
      # (launch-configs/reference/mae-s2.yaml)
      path: ../../models/trained/mdn.onnx
      formulation: steering
      output: steering
    node:
      inference_rate_hz: 12.0
      max_frame_age_ms: 100.0
      camera_timeout_ms: 250.0
      stall_timeout_ms: 300.0
    control:
      calibration: {sign: 1.0, offset_rad: 0.0}
      smoothing: {kind: "off"}
      gate: {max_angle_rad: 4.5, max_rate_rad_s: 5.5}
    pacmod:
      dbc_version: "3.4"
      max_steering_wheel_angle_rad: 8.0
      rotation_rate_rad_s: 3.0
      report_timeout_ms: 100
      setpoint_timeout_ms: 250
      # torque scaling on the real car is uncertain: confirm with `e2e-steer can decode`
      intervention_torque_threshold_raw: 2.0
      intervention_torque_duration_ms: 100
    speed:
      enabled: true
      # made from a prior human drive with `e2e-steer trajectory extract BAG -o expert.csv`
      trajectory_file: /var/lib/e2e-steer/expert.csv
      target: {scale: 0.8, min_speed_m_s: 0.0, max_speed_m_s: 11.1}
    io:
      camera_topic: /interfacea/link2/image/compressed
      camera_type: compressed
      pose_topic: /current_pose
      engage_topic: /e2e_steer/engage
      # who may engage: only an e2e_steer_msgs/EngageRequest with the token of
      # engage_token_file (one line, >= 16 characters); a Bool true on
      # engage_topic is refused, a Bool false always disengages. The systemd
      # unit hands the token over as a credential (LoadCredential= of
      # /etc/e2e-steer/engage.token, chmod 600 root), hence this path.
      engage_auth: token
      engage_request_topic: /e2e_steer/engage_request
      engage_token_file: /run/credentials/e2e-steer.service/engage.token
      # DDS stays on this computer (the camera driver runs here too)
      dds_discovery: localhost
      engage_min_interval_ms: 1000
      can_interface: can0
      intervention_log: /var/lib/e2e-steer/interventions.jsonl
      publish_can_frames: true
      # -1: off. 0 (idle CPUs poll) or the C1 exit latency keeps the node's CPUs out of
      # deep idle states; needs access to /dev/cpu_dma_latency (systemd/README.md)
      cpu_dma_latency_us: -1
      # stop (exit 1, for systemd to restart) if the wall clock steps back: the
      # DDS library's best-effort subscriptions go quiet then (systemd/README.md)
      exit_on_wall_clock_step_back: true
