cmake_minimum_required(VERSION 3.8)
project(qg_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/EncoderSample.msg"
  "msg/CurrentCommand.msg"
  "msg/TrackingError.msg"
  "msg/StepInjection.msg"
  "msg/StepInjectionSet.msg"
  "msg/PlantDiagnostics.msg"
  "msg/PlantStatus.msg"
  "msg/EpisodeStatus.msg"
  "srv/StartEpisode.srv"
  "srv/SplitBag.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
