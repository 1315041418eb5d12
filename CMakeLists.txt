# edge_servo for a ROS 2 (Jazzy) colcon workspace: generates the package's messages (msg/*.msg)
# for C, C++ and Python, builds the Rust nodes with cargo and installs them where `ros2 run` and
# launch files look:
#
#   <prefix>/lib/edge_servo/{sim_joint_state,sim_camera,edge_extractor,impedance_trajectory,
#                            joint_feedforward,edge_servo}
#   <prefix>/share/edge_servo/{package.xml,params/,urdf/,launch/,bags/,msg/}
#
# The Rust build goes to CARGO_TARGET_DIR when that is set in the environment at configure
# time, else to the source tree's target/ (where `cargo build` puts it), so the two share one
# build; -DEDGE_SERVO_CARGO_TARGET_DIR=DIR overrides both. scripts/colcon-build.sh builds a
# workspace around this repository without a ROS install (README: "Dropping the nodes into a cell").
cmake_minimum_required(VERSION 3.16)
project(edge_servo C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

# --- messages -------------------------------------------------------------------------------
file(GLOB EDGE_SERVO_MSGS RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg")
list(SORT EDGE_SERVO_MSGS)
rosidl_generate_interfaces(${PROJECT_NAME}
  ${EDGE_SERVO_MSGS}
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)
ament_export_dependencies(rosidl_default_runtime)

# --- the Rust nodes -------------------------------------------------------------------------
find_program(EDGE_SERVO_CARGO cargo
  HINTS "$ENV{CARGO_HOME}/bin" "$ENV{HOME}/.cargo/bin"
  DOC "cargo, to build the Rust nodes")
if(NOT EDGE_SERVO_CARGO)
  message(FATAL_ERROR
    "edge_servo: cargo not found. Install the Rust toolchain (https://rustup.rs or your "
    "distribution's cargo) and put cargo on PATH, or pass -DEDGE_SERVO_CARGO=/path/to/cargo.")
endif()

# Cargo.toml's rust-version; distribution packages of cargo are often older (Ubuntu Noble's
# `cargo`, what rosdep installs for the `cargo` key, is 1.75).
set(EDGE_SERVO_MIN_RUST 1.88)
execute_process(COMMAND "${EDGE_SERVO_CARGO}" --version
  OUTPUT_VARIABLE EDGE_SERVO_CARGO_VERSION OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE EDGE_SERVO_CARGO_RC)
string(REGEX MATCH "[0-9]+\\.[0-9]+(\\.[0-9]+)?" EDGE_SERVO_CARGO_V "${EDGE_SERVO_CARGO_VERSION}")
if(NOT EDGE_SERVO_CARGO_RC EQUAL 0 OR EDGE_SERVO_CARGO_V VERSION_LESS EDGE_SERVO_MIN_RUST)
  message(FATAL_ERROR
    "edge_servo: needs cargo ${EDGE_SERVO_MIN_RUST} or newer, found '${EDGE_SERVO_CARGO_VERSION}' "
    "(${EDGE_SERVO_CARGO}). Install a current toolchain with rustup (https://rustup.rs) and put "
    "~/.cargo/bin first on PATH, or pass -DEDGE_SERVO_CARGO=/path/to/cargo. The first build "
    "downloads the crates from crates.io (`cargo fetch` beforehand for an offline build).")
endif()

if(NOT EDGE_SERVO_CARGO_TARGET_DIR)
  if(NOT "$ENV{CARGO_TARGET_DIR}" STREQUAL "")
    set(EDGE_SERVO_CARGO_TARGET_DIR "$ENV{CARGO_TARGET_DIR}")
  else()
    get_filename_component(EDGE_SERVO_CARGO_TARGET_DIR "${CMAKE_CURRENT_SOURCE_DIR}/target" REALPATH)
  endif()
endif()
get_filename_component(EDGE_SERVO_CARGO_TARGET_DIR "${EDGE_SERVO_CARGO_TARGET_DIR}" ABSOLUTE
  BASE_DIR "${CMAKE_CURRENT_SOURCE_DIR}")
message(STATUS "edge_servo: cargo ${EDGE_SERVO_CARGO}, target dir ${EDGE_SERVO_CARGO_TARGET_DIR}")

# cargo by the real path of the sources: colcon reaches them through a symlink in the
# workspace, and a crate seen at another path is compiled again.
get_filename_component(EDGE_SERVO_SOURCE_DIR "${CMAKE_CURRENT_SOURCE_DIR}" REALPATH)

set(EDGE_SERVO_BINARIES
  sim_joint_state sim_camera edge_extractor impedance_trajectory joint_feedforward edge_servo)
set(EDGE_SERVO_BINARY_FILES "")
foreach(bin IN LISTS EDGE_SERVO_BINARIES)
  list(APPEND EDGE_SERVO_BINARY_FILES "${EDGE_SERVO_CARGO_TARGET_DIR}/release/${bin}")
endforeach()

# Always run: cargo itself knows whether anything changed (a no-op build takes a second).
add_custom_target(edge_servo_cargo_build ALL
  COMMAND "${CMAKE_COMMAND}" -E env "CARGO_TARGET_DIR=${EDGE_SERVO_CARGO_TARGET_DIR}"
    "${EDGE_SERVO_CARGO}" build --release --bins --locked
    --manifest-path "${EDGE_SERVO_SOURCE_DIR}/Cargo.toml"
  WORKING_DIRECTORY "${EDGE_SERVO_SOURCE_DIR}"
  COMMENT "cargo build --release --bins (edge_servo nodes)"
  USES_TERMINAL
  VERBATIM)

install(PROGRAMS ${EDGE_SERVO_BINARY_FILES} DESTINATION lib/${PROJECT_NAME})

# --- the package's files --------------------------------------------------------------------
# cell::find_share_dir() finds <prefix>/share/edge_servo from <prefix>/lib/edge_servo/<binary>.
install(DIRECTORY params urdf launch DESTINATION share/${PROJECT_NAME})
if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/bags")
  install(DIRECTORY bags DESTINATION share/${PROJECT_NAME})
endif()

ament_package()
