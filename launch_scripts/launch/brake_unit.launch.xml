<!--
  One brake unit (plant, controller, disturbance generator) for people with ROS 2 installed:
    BRAKE_BIN=/path/to/target/release ros2 launch launch_scripts/launch/brake_unit.launch.xml \
        ns:=/brake scenario:=$PWD/launch_scripts/scenarios/paper_steps.yaml
  The same binaries, arguments and parameter files as `brake_launch` with one unit. The nodes
  are plain executables (not an ament package), so they are started with <executable>.
  With record:=true readers:=2 readers_per_topic:=2 the recorder bags the unit, from step 0 on
  every topic, into the directory bag:=...
  (must not exist) and the plant waits for it as well as for the controller.
-->
<launch>
  <arg name="ns" default="/brake"/>
  <arg name="scenario" default="$(dirname)/../scenarios/paper_steps.yaml"/>
  <arg name="duration" default="2.05"/>
  <arg name="params" default="$(dirname)/../params"/>
  <arg name="record" default="false"/>
  <arg name="bag" default="out/bags/brake_unit"/>
  <!-- Readers of supporting_force the plant waits for: 1 (controller), 2 with record:=true;
       readers_per_topic 2 with record:=true makes it wait for the recorder on every topic. -->
  <arg name="readers" default="1"/>
  <arg name="readers_per_topic" default="0"/>
  <executable if="$(var record)" cmd="$(env BRAKE_BIN)/brake_recorder --ros-args -r __ns:=$(var ns) -p output:=$(var bag)" output="screen"/>
  <executable cmd="$(env BRAKE_BIN)/brake_controller --ros-args -r __ns:=$(var ns) --params-file $(var params)/brake_controller.yaml -p node.wait_for_demand:=true" output="screen"/>
  <executable cmd="$(env BRAKE_BIN)/brake_disturbance --ros-args -r __ns:=$(var ns) -p scenario:=$(var scenario)" output="screen"/>
  <executable cmd="$(env BRAKE_BIN)/brake_plant_sim --ros-args -r __ns:=$(var ns) --params-file $(var params)/brake_plant_sim.yaml -p node.wait_for_disturbance:=true -p node.duration:=$(var duration) -p node.wait_for_subscribers:=$(var readers) -p node.min_readers_per_topic:=$(var readers_per_topic)" output="screen"/>
</launch>
