cmake_minimum_required(VERSION 3.8)
project(zeppelin_swarm_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AgentState.msg"
  "msg/InputCommand.msg"
  "msg/LeaderState.msg"
  "msg/LeaderEstimate.msg"
  "msg/JerkSegment.msg"
  "msg/Hyperplanes.msg"
  "msg/LeaderProposal.msg"
  "msg/FormationVote.msg"
  "msg/PlannedTrajectory.msg"
  "msg/Reference.msg"
  "msg/MissionStart.msg"
  "msg/OpsState.msg"
  "srv/Takeoff.srv"
  "srv/Land.srv"
  "srv/GoTo.srv"
  DEPENDENCIES std_msgs builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
