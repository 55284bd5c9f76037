cmake_minimum_required(VERSION 3.16)
project(antenna_interfaces)

if(SKBUILD)
  # Built by `pip install .` (scikit-build-core): the ROS 2 prefix is the Python environment.
  get_filename_component(_env_prefix "${Python_EXECUTABLE}" DIRECTORY)
  get_filename_component(_env_prefix "${_env_prefix}" DIRECTORY)
  if(NOT DEFINED ENV{AMENT_PREFIX_PATH})
    set(ENV{AMENT_PREFIX_PATH} "${_env_prefix}")
  endif()
  list(APPEND CMAKE_PREFIX_PATH "${_env_prefix}")
  set(Python3_EXECUTABLE "${Python_EXECUTABLE}")
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PointingCommand.msg"
  "msg/VelocityCommand.msg"
  "msg/EncoderState.msg"
  "msg/ServoAxis.msg"
  "msg/ServoState.msg"
  "msg/PointingCorrection.msg"
  "msg/WindDisturbance.msg"
  "msg/RfBeamError.msg"
  "msg/Inclinometers.msg"
  "msg/DriveState.msg"
  "srv/LoadFile.srv"
  "srv/SetMode.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

# ROS 2 wheels from PyPI (pip install .): their exported *__rosidl_generator_py targets name the
# Python include dir of the machine they were built on; keep only include dirs that exist here.
# Run last, when every dependency (service_msgs too, found by rosidl for srv) has been imported.
include(cmake/drop_missing_include_dirs.cmake)
drop_missing_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
