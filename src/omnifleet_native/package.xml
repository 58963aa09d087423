<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>omnifleet_native</name>
  <version>0.1.0</version>
  <description>Compiled planning core of omnifleet (C++17, pybind11): BFS distance tables, PIBT and the LaCAM* search with iterative refinement, called from omnifleet_core.planning.</description>
  <maintainer email="maintainers@omnifleet.dev">omnifleet maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>ament_cmake_python</buildtool_depend>
  <build_depend>pybind11-dev</build_depend>
  <build_depend>python3-dev</build_depend>
  <exec_depend>python3-numpy</exec_depend>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
