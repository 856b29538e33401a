<!--
  Only the controller, against a real rig whose driver publishes `supporting_force` and
  `pressure` and takes `valve_command` under the namespace (real-time timing, 2 kHz):
    BRAKE_BIN=/path/to/target/release ros2 launch launch_scripts/launch/brake_rig_controller.launch.xml ns:=/rig1
-->
<launch>
  <arg name="ns" default="/brake"/>
  <arg name="params" default="$(dirname)/../params"/>
  <executable cmd="$(env BRAKE_BIN)/brake_controller --ros-args -r __ns:=$(var ns) --params-file $(var params)/brake_controller.yaml -p node.mode:=real_time -p integration.step:=0.0005 -p integration.substeps:=10" output="screen"/>
</launch>
