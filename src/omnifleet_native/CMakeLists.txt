cmake_minimum_required(VERSION 3.16)
project(omnifleet_native CXX)

# The compiled planning core: the Python package omnifleet_native (omnifleet_native/__init__.py) with
# the extension module omnifleet_native._core, installed into PYTHON_INSTALL_DIR. omnifleet_core.planning.native loads it and
# refuses a build whose SOURCE_HASH differs from the sources beside it (a stale build).
find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)

# pybind11: Debian/ROS (apt install pybind11-dev) ships its CMake config; the PyPI wheel
# (requirements.txt) tells where its own is.
find_package(pybind11 CONFIG QUIET)
if(NOT pybind11_FOUND)
  execute_process(COMMAND "${Python3_EXECUTABLE}" -m pybind11 --cmakedir
                  OUTPUT_VARIABLE PYBIND11_CMAKE_DIR OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "omnifleet_native needs pybind11: apt install pybind11-dev, or pip install pybind11 "
                        "(pinned in requirements.txt) into the Python of ${Python3_EXECUTABLE}")
  endif()
  find_package(pybind11 CONFIG REQUIRED HINTS "${PYBIND11_CMAKE_DIR}")
endif()

if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

# The hash of the sources, compiled in; the same recipe as native.py's source_hash():
# sha256 over "<sha256 of file>\n" for each file of src/ in name order.
file(GLOB CORE_SOURCES RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
     "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp" "${CMAKE_CURRENT_SOURCE_DIR}/src/*.hpp")
list(SORT CORE_SOURCES)
set(ALL_HASHES "")
foreach(f ${CORE_SOURCES})
  file(SHA256 "${CMAKE_CURRENT_SOURCE_DIR}/${f}" h)
  string(APPEND ALL_HASHES "${h}\n")
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${f}")
endforeach()
string(SHA256 SOURCE_HASH "${ALL_HASHES}")

pybind11_add_module(omnifleet_native_core NO_EXTRAS ${CORE_SOURCES})
set_target_properties(omnifleet_native_core PROPERTIES OUTPUT_NAME _core)
target_compile_definitions(omnifleet_native_core PRIVATE OMNIFLEET_NATIVE_SOURCE_HASH="${SOURCE_HASH}")
target_compile_options(omnifleet_native_core PRIVATE -O2 -Wall -Wextra)

ament_python_install_package(omnifleet_native)   # also registers the PYTHONPATH environment hook
install(TARGETS omnifleet_native_core LIBRARY DESTINATION "${PYTHON_INSTALL_DIR}/omnifleet_native")

ament_package()
