cmake_minimum_required(VERSION 3.10)
project(brake_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ForceDemand.msg"
  "msg/BrakeState.msg"
  "msg/ValveCommand.msg"
  "msg/ControllerState.msg"
  "msg/SupportingForce.msg"
  "msg/Friction.msg"
  "msg/Suspension.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
