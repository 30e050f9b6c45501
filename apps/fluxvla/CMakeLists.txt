add_executable(fluxvla main.cc commands_config.cc commands_registry.cc modules.cc)
target_link_libraries(fluxvla PRIVATE fluxvla::core CLI11::CLI11)
target_include_directories(fluxvla PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
fluxvla_project_target(fluxvla)
