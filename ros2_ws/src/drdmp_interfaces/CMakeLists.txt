# drdmp_interfaces: the typed messages, service and action of the drdmp stack (docs/ros_stack.md).
# A plain rosidl package: `colcon build` on a full ROS 2 Jazzy install builds it as it is; the
# project's `make setup` builds it from the PyPI wheels (see docs/setup.md).
cmake_minimum_required(VERSION 3.8)
project(drdmp_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/DmpSpec.msg"
  "msg/FoldScript.msg"
  "msg/RolloutRequest.msg"
  "msg/RolloutResult.msg"
  "msg/ScoreRequest.msg"
  "msg/RewardTerms.msg"
  "msg/UpdateInfo.msg"
  "msg/LearnerProgress.msg"
  "msg/LearnerSettings.msg"
  "srv/ScoreRollout.srv"
  "action/ExecuteRollout.action"
  DEPENDENCIES builtin_interfaces trajectory_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
