cmake_minimum_required(VERSION 3.25)
project(fluxvla VERSION 0.1.0 LANGUAGES CXX)

# Build options (STYLE.md 22). Defaults give the full CPU build that CI runs.
option(FLUXVLA_BUILD_TESTS "Build unit and integration tests" ON)
option(FLUXVLA_BUILD_BENCHMARKS "Build benchmarks under bench/" ON)
option(FLUXVLA_WITH_TORCH "Build the libtorch-based layers (models, train)" ON)
option(FLUXVLA_WITH_CUDA "Build CUDA code paths (needs the CUDA toolkit)" OFF)
option(FLUXVLA_SANITIZE "Instrument with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(FLUXVLA_WERROR "Treat warnings in project code as errors" ON)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(FluxvlaHelpers)

# Third-party dependencies, all from Debian packages (scripts/bootstrap installs them).
find_package(Threads REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)

if(FLUXVLA_WITH_TORCH)
  include(FluxvlaTorch)
endif()
include(FluxvlaMujoco)

if(FLUXVLA_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
endif()

add_subdirectory(src/fluxvla)
add_subdirectory(apps/fluxvla)
if(FLUXVLA_BUILD_TESTS)
  add_subdirectory(tests)
  # The robot side (DESIGN.md section 3): runner, operators, post-processing and the serving
  # client with their tests, built in CI with FLUXVLA_WITH_TORCH=OFF (scripts/test, stage robot-side).
  get_property(robot_side_tests GLOBAL PROPERTY FLUXVLA_ROBOT_SIDE_TESTS)
  add_custom_target(robot_side)
  add_dependencies(robot_side fluxvla ${robot_side_tests})
endif()
if(FLUXVLA_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
