cmake_minimum_required(VERSION 3.16)
project(theodolite_comp_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TheodoliteAngles.msg"
  "msg/ShipAttitude.msg"
  "msg/CompensatedAngles.msg"
  "msg/CalibrationResult.msg"
  "msg/ShipState.msg"
  "msg/CalibrationState.msg"
  "srv/StartCalibration.srv"
  "srv/AbortCalibration.srv"
  DEPENDENCIES std_msgs
)

include(cmake/pypi_wheel_fixups.cmake)
theodolite_fix_foreign_python_includes()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
