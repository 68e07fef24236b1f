# The real-time HIL scenario of tests/hil_realtime_vm.rs (run in the VM by
# scripts/vm-tests.sh) and of the fast-vs-real-time agreement figures in
# docs/hil.md: the CI road of the trained model (seed 301, 60 m, gravel),
# both directions at 0.3 of the expert's speed, a 240x151 camera
# (`crop_low`) at 2 Hz, poses at 10 Hz, and one scripted driver torque on
# the wheel (an intervention the node must detect on its own), 6 s after
# the first leg's start at the earliest and once the node has been engaged
# for 3 s (on a starved emulated CPU the first engage can come late, or the
# node's watchdog disengage it), and a step of the wall clock in the reverse
# leg (the harness steps the VM's real clock). Sized for an emulated (TCG) VM on a loaded 2-core
# host, where PilotNet takes about 0.4-1.4 s per frame (docs/hil.md
# "Real-time mode").
#   e2e-steer hil --scenario tests/data/hil/realtime.yaml --can vcan0   (in the VM)
#   e2e-steer hil --scenario tests/data/hil/realtime.yaml --fast
name: realtime
track:
  generator: {seed: 301, length_m: 60, style: gravel, lane_width_m: 4.0, side_roads: 0}
directions: [forward, reverse]
speed_fraction: 0.3
protocol: driver
node_params: realtime-params.yaml
camera: {width_px: 240, height_px: 151, rate_hz: 2.0, render: crop_low}
pose_rate_hz: 10.0
faults:
  - {at_s: 6.0, after_engaged_s: 3.0, kind: driver_torque, raw: 4.0, duration_s: 0.4}
  # the VM's wall clock (the node's and the camera's) an hour forward, once
  # the node has steered the reverse leg for 3 s: it must not notice
  - {at_s: 24.0, after_engaged_s: 3.0, kind: wall_clock_step, step_s: 3600}
outputs: {plots: false, mcap_camera_hz: 1.0}
