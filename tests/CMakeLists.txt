# Shared test main: gtest, log level, FLUXVLA_SOURCE_DIR lookup (see test_support.h).
add_library(fluxvla_test_main STATIC test_main.cc test_support.cc)
target_link_libraries(fluxvla_test_main PUBLIC fluxvla::core GTest::gtest)
target_include_directories(fluxvla_test_main PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
fluxvla_project_target(fluxvla_test_main)

add_subdirectory(core)
add_subdirectory(runtime)
add_subdirectory(io)
add_subdirectory(data)
add_subdirectory(apps)
if(FLUXVLA_WITH_TORCH)
  add_subdirectory(stack)
endif()
