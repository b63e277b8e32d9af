cmake_minimum_required(VERSION 3.16)
project(railvib_ros C CXX)

# One build description for both front ends:
#   * colcon / ament in a ROS 2 Jazzy workspace (`colcon build`, `colcon test`);
#   * setup.py (`pip install '.[ros]'`), which configures, builds and installs this project into
#     a staging prefix and repackages the result into the wheel (see setup.py).

if(NOT CMAKE_C_STANDARD)
  set(CMAKE_C_STANDARD 99)
endif()
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

# --- ROS 2 PyPI wheels workaround (docs/install.md, "ROS wheels") ---------------------------
# The *__rosidl_generator_py imported targets exported by the PyPI wheels carry the include
# directories of the container that built the wheels (/opt/python/cp311-cp311/...), which do
# not exist here, and CMake refuses targets that use them.  Replace every include directory
# that does not exist by the local Python and NumPy include directories.  This only rewrites
# the in-memory target properties (nothing on disk changes, so it is idempotent) and is a
# no-op in a regular ROS installation, whose paths exist.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
get_property(_railvib_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _railvib_imported)
  get_target_property(_type ${_target} TYPE)
  if(_type STREQUAL "INTERFACE_LIBRARY" OR _type STREQUAL "SHARED_LIBRARY"
      OR _type STREQUAL "STATIC_LIBRARY" OR _type STREQUAL "UNKNOWN_LIBRARY")
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(_dirs)
      set(_fixed "")
      set(_changed FALSE)
      foreach(_dir IN LISTS _dirs)
        if(_dir MATCHES "^/" AND NOT EXISTS "${_dir}")
          set(_changed TRUE)
        else()
          list(APPEND _fixed "${_dir}")
        endif()
      endforeach()
      if(_changed)
        list(APPEND _fixed ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
        list(REMOVE_DUPLICATES _fixed)
        set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
        message(STATUS "railvib_ros: fixed non-existent include dirs of ${_target}")
      endif()
    endif()
  endif()
endforeach()

# --- messages: msg/*.msg is the single source of truth ----------------------------------------
file(GLOB _railvib_msgs RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg")
list(SORT _railvib_msgs)
# The pip wheel (setup.py) is used from Python only: rclpy and the Fast DDS RMW read the C
# typesupports (rosidl_generator_c, typesupport_c, fastrtps_c, introspection_c) and the Python
# extension modules; the C++ generator and its three typesupports would be half of the
# compilation (docs/install.md, "Build time").  A colcon workspace keeps all of them (OFF).
option(RAILVIB_ROS_PYTHON_ONLY "generate only what Python messages need (no C++ typesupports)"
  OFF)
if(RAILVIB_ROS_PYTHON_ONLY)
  set(_railvib_cpp_generators rosidl_generator_cpp rosidl_typesupport_cpp
    rosidl_typesupport_fastrtps_cpp rosidl_typesupport_introspection_cpp)
  set(_railvib_kept "")
  foreach(_extension IN LISTS AMENT_EXTENSIONS_rosidl_generate_idl_interfaces)
    string(REPLACE ":" ";" _parts "${_extension}")
    list(GET _parts 0 _generator)
    if(NOT _generator IN_LIST _railvib_cpp_generators)
      list(APPEND _railvib_kept "${_extension}")
    endif()
  endforeach()
  set(AMENT_EXTENSIONS_rosidl_generate_idl_interfaces ${_railvib_kept})
  message(STATUS "railvib_ros: Python-only messages, generators: ${_railvib_kept}")
endif()
rosidl_generate_interfaces(${PROJECT_NAME}
  ${_railvib_msgs}
  DEPENDENCIES builtin_interfaces std_msgs
)

# --- the hand-written Python package ----------------------------------------------------------
# rosidl_generate_interfaces() has already called ament_python_install_package(railvib_ros) for
# the generated part (railvib_ros/msg, the typesupport extensions and an *empty* __init__.py);
# a second ament_python_install_package() for the same package name would define the same
# targets twice.  So the hand-written modules are installed with a plain install(DIRECTORY)
# declared *after* the generated one: install rules run in order, so our __init__.py replaces
# the empty generated one and every railvib_ros/**/*.py is included automatically.
install(DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/${PROJECT_NAME}/"
  DESTINATION "${PYTHON_INSTALL_DIR}/${PROJECT_NAME}"
  PATTERN "__pycache__" EXCLUDE
  PATTERN "*.pyc" EXCLUDE
  PATTERN "*.so" EXCLUDE
  REGEX "/${PROJECT_NAME}/msg$" EXCLUDE
)

# Scenario files: share/railvib_ros/config for ROS users, railvib_ros/scenarios for
# importlib.resources (the same layout as the pip wheel).
if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/config")
  install(DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/config/"
    DESTINATION "share/${PROJECT_NAME}/config"
    FILES_MATCHING PATTERN "*.yaml"
  )
  install(DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/config/"
    DESTINATION "${PYTHON_INSTALL_DIR}/${PROJECT_NAME}/scenarios"
    FILES_MATCHING PATTERN "*.yaml"
  )
endif()

# --- executables for `ros2 run railvib_ros <name>` --------------------------------------------
# The console scripts are declared once, in pyproject.toml [project.scripts]; generate one small
# wrapper per script into lib/railvib_ros/.
file(READ "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml" _pyproject)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml")
string(REGEX MATCH "\\[project\\.scripts\\][^[]*" _scripts_section "${_pyproject}")
string(REGEX MATCHALL "[A-Za-z0-9_]+ *= *\"[A-Za-z0-9_.]+:[A-Za-z0-9_]+\"" _scripts
  "${_scripts_section}")
if(NOT _scripts)
  message(FATAL_ERROR "no [project.scripts] entries found in pyproject.toml")
endif()
foreach(_entry IN LISTS _scripts)
  string(REGEX REPLACE "^([A-Za-z0-9_]+) *= *\"([A-Za-z0-9_.]+):([A-Za-z0-9_]+)\"$"
    "\\1;\\2;\\3" _parts "${_entry}")
  list(GET _parts 0 _script_name)
  list(GET _parts 1 _script_module)
  list(GET _parts 2 _script_function)
  configure_file("${CMAKE_CURRENT_SOURCE_DIR}/scripts/entry_point.py.in"
    "${CMAKE_CURRENT_BINARY_DIR}/scripts/${_script_name}" @ONLY)
  install(PROGRAMS "${CMAKE_CURRENT_BINARY_DIR}/scripts/${_script_name}"
    DESTINATION "lib/${PROJECT_NAME}")
endforeach()

if(BUILD_TESTING)
  find_package(ament_cmake_pytest REQUIRED)
  # `colcon test` runs the test suite against this workspace's install tree.  The working
  # directory is the build directory, so that the source tree is not on sys.path.
  ament_add_pytest_test(test_messages "${CMAKE_CURRENT_SOURCE_DIR}/test/test_messages.py"
    WORKING_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}"
    TIMEOUT 300
  )
  # The whole suite; test/test_colcon.py skips itself here (no colcon build inside colcon).
  ament_add_pytest_test(pytest "${CMAKE_CURRENT_SOURCE_DIR}/test"
    WORKING_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}"
    TIMEOUT 1800
    ENV RAILVIB_NESTED_COLCON_TEST=1
  )
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
