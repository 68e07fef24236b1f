<?xml version="1.0"?>
<!--
  Starts the e2e_steer node (the `e2e-steer` binary; not a ROS package, so it
  is launched as an executable) with a parameters file in the
  `e2e_steer: ros__parameters:` format.

    ros2 launch launch-configs/e2e_steer.launch.xml
    ros2 launch launch-configs/e2e_steer.launch.xml params_file:=$PWD/launch-configs/sim.yaml
    ros2 launch launch-configs/e2e_steer.launch.xml bin:=$PWD/target/release/e2e-steer log:=e2e_steer=debug

  ROS_DOMAIN_ID / ROS_AUTOMATIC_DISCOVERY_RANGE are taken from the environment
  ros2 launch runs in, as for any ROS 2 node.
-->
<launch>
  <arg name="params_file" default="$(dirname)/lexus.yaml"
       description="ROS 2 parameters file (e2e_steer: ros__parameters: ...)"/>
  <arg name="bin" default="e2e-steer"
       description="the e2e-steer binary (on PATH, or an absolute path)"/>
  <arg name="log" default="info"
       description="tracing filter, e.g. info or e2e_steer=debug"/>

  <executable cmd="$(var bin) run --params $(var params_file)" name="e2e_steer" output="screen">
    <env name="E2E_STEER_LOG" value="$(var log)"/>
  </executable>
</launch>
