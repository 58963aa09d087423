# Included into the interface packages' CMake projects by scripts/setup (CMAKE_PROJECT_<name>_INCLUDE,
# right after their project()): generate and compile only what this Python stack loads. rclpy imports
# a package's <pkg>_s__rosidl_typesupport_c module (rosidl_generator_py); its C type support dispatch
# (rosidl_typesupport_c) hands rmw_fastrtps_cpp two type supports: rosidl_typesupport_fastrtps_c, which
# serializes, and rosidl_typesupport_introspection_c, from which rmw_fastrtps_shared_cpp's
# TypeSupport::register_type_object_representation builds the type's XTypes TypeObject when a publisher,
# subscription, service or client registers its type. Without the introspection type support that
# lookup fails and leaves its error set ("Type support not from this implementation"), and the next
# error of the process prints an "error state is being overwritten" block. The C++ code
# (rosidl_generator_cpp, rosidl_typesupport_cpp, rosidl_typesupport_fastrtps_cpp,
# rosidl_typesupport_introspection_cpp) goes unused. A plain colcon build (without this file) generates
# every type support, as on a ROS 2 Jazzy install.
# The generators register themselves when found: find them here, then drop the unused ones.
find_package(rosidl_default_generators REQUIRED)
list(FILTER AMENT_EXTENSIONS_rosidl_generate_idl_interfaces EXCLUDE REGEX
  "^rosidl_(generator_cpp|typesupport_cpp|typesupport_fastrtps_cpp|typesupport_introspection_cpp):")
message(STATUS "rosidl generators used (scripts/rosidl_python_only.cmake): ${AMENT_EXTENSIONS_rosidl_generate_idl_interfaces}")
