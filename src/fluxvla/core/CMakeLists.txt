# fluxvla::core — configuration, registry, Array/Sample, errors, logging, RNG, timing, threads.
# Depends on no other fluxvla layer and never on libtorch.
fluxvla_add_library(core
  SOURCES
    array.cc
    check.cc
    config_io.cc
    config_loader.cc
    config_path.cc
    config_value.cc
    dtype.cc
    logging.cc
    option_type.cc
    options.cc
    process.cc
    registry.cc
    rng.cc
    sample.cc
    text.cc
    thread_pool.cc
    timing.cc
    version.cc
  PUBLIC_LIBS fmt::fmt nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE_LIBS yaml-cpp spdlog::spdlog)
target_compile_definitions(fluxvla_core PRIVATE
  FLUXVLA_VERSION="${PROJECT_VERSION}" FLUXVLA_BUILD_TYPE="${CMAKE_BUILD_TYPE}")
