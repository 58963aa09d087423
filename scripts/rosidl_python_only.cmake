# Included into the interface packages' CMake projects by scripts/setup (CMAKE_PROJECT_<name>_INCLUDE,
# right after their project()): generate and compile only what this Python stack loads. rclpy imports
# a package's <pkg>_s__rosidl_typesupport_c module (rosidl_generator_py), and its C type support
# dispatch (rosidl_typesupport_c) then needs rmw_fastrtps_cpp's C type support
# (rosidl_typesupport_fastrtps_c) alone; the C++ code (rosidl_generator_cpp, rosidl_typesupport_cpp,
# rosidl_typesupport_fastrtps_cpp) and the introspection type supports go unused. A plain colcon build
# (without this file) generates every type support, as on a ROS 2 Jazzy install.
# The generators register themselves when found: find them here, then drop the unused ones.
find_package(rosidl_default_generators REQUIRED)
set(STATIC_ROSIDL_TYPESUPPORT_C rosidl_typesupport_fastrtps_c)
list(FILTER AMENT_EXTENSIONS_rosidl_generate_idl_interfaces EXCLUDE REGEX
  "^rosidl_(generator_cpp|typesupport_cpp|typesupport_fastrtps_cpp|typesupport_introspection_c|typesupport_introspection_cpp):")
message(STATUS "rosidl generators used (scripts/rosidl_python_only.cmake): ${AMENT_EXTENSIONS_rosidl_generate_idl_interfaces}")
