cmake_minimum_required(VERSION 3.8)
project(avgen_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AcousticGrid.msg"
  "msg/BinauralAudio.msg"
  "msg/DecisionRequest.msg"
  "msg/DiscreteAction.msg"
  "msg/EpisodeStatus.msg"
  "msg/Heartbeat.msg"
  "msg/Waypoint.msg"
  "srv/ResetEpisode.srv"
  "action/FindSound.action"
  DEPENDENCIES std_msgs geometry_msgs nav_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
