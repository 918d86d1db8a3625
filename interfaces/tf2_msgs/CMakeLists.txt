cmake_minimum_required(VERSION 3.20)
project(tf2_msgs)

# Vendored subset of ROS 2 Jazzy's tf2_msgs: msg/TFMessage only (see package.xml).
# Built by `make venv` against the ros-jazzy PyPI wheels installed in the venv.
find_package(ament_cmake REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

# The wheels' exported <pkg>__rosidl_generator_py targets (geometry_msgs, std_msgs,
# builtin_interfaces, ...) carry the include paths of the machine that built them
# (/opt/python/cp311-cp311/...), which CMake rejects: give them this interpreter's.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
get_directory_property(_imported IMPORTED_TARGETS)
foreach(_target IN LISTS _imported)
  if(_target MATCHES "__rosidl_generator_py$")
    set_target_properties(${_target} PROPERTIES
      INTERFACE_INCLUDE_DIRECTORIES "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
