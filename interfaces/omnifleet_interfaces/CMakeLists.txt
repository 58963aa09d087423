cmake_minimum_required(VERSION 3.16)
project(omnifleet_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Waypoint.msg"
  "msg/GoalRejection.msg"
  "msg/RobotProgress.msg"
  "msg/RobotOutcome.msg"
  "msg/FiducialSighting.msg"
  "msg/LatchState.msg"
  "msg/Coupling.msg"
  "msg/Couplings.msg"
  "msg/RobotMode.msg"
  "msg/RobotModes.msg"
  "srv/ClaimRobots.srv"
  "msg/Collision.msg"
  "msg/TaskState.msg"
  "msg/TaskQueue.msg"
  "action/NavigateWaypoints.action"
  "action/FleetMove.action"
  "action/Dock.action"
  "action/Undock.action"
  "action/ExecuteTask.action"
  DEPENDENCIES builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
