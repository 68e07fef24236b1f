# The second real-time HIL scenario of tests/hil_realtime_vm.rs (run in the
# VM by scripts/vm-tests.sh): realtime.yaml's road, forward only, and the
# VM's wall clock (the node's and the camera's) stepped an hour back once the
# node has steered for 2 s. After such a step the DDS library's best-effort
# subscriptions (the camera's) receive nothing in that process
# (docs/reliability.md, 2c), so the node must stop for a restart
# (io.exit_on_wall_clock_step_back): ENABLE=0 on the bus, exit status 1.
#   e2e-steer hil --scenario tests/data/hil/realtime-clock-back.yaml --can vcan0   (in the VM, as root)
name: realtime-clock-back
track:
  generator: {seed: 301, length_m: 60, style: gravel, lane_width_m: 4.0, side_roads: 0}
directions: [forward]
speed_fraction: 0.3
protocol: driver
node_params: realtime-params.yaml
camera: {width_px: 240, height_px: 151, rate_hz: 2.0, render: crop_low}
pose_rate_hz: 10.0
faults:
  - {at_s: 4.0, after_engaged_s: 2.0, kind: wall_clock_step, step_s: -3600}
outputs: {plots: false, mcap_camera_hz: 0}
